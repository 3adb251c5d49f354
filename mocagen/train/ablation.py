"""Ablation runner: train the paper's loss combinations with one config and evaluate each.

Variants: ``full`` (every term of the config on); each render-and-compare term dropped in
turn (``-rpj``, ``-msk``, ``-adv``), the way DenseRaC's ablation table drops terms one at
a time; ``supervised`` (only L_rec + L_rgr: what the render-and-compare terms add); and
``-rec-rgr`` (no 3-D supervision: L_rpj + L_msk + L_adv alone, what render-and-compare
learns by itself). Variants whose terms are all off in the config are left out. Each
variant trains into ``OUT/<name>`` (``-`` written ``no_``); results go to
``OUT/ablation.json``.
"""

from __future__ import annotations

import copy
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from mocagen.files import write_atomic
from mocagen.train.config import TrainConfig
from mocagen.train.evaluate import evaluate, evaluate_mean, format_table
from mocagen.train.losses import TERMS
from mocagen.train.trainer import train

VARIANTS: dict[str, tuple[str, ...]] = {
    "full": (),
    "-msk": ("msk",),
    "-adv": ("adv",),
    "-rpj": ("rpj",),
    "supervised": ("rpj", "msk", "adv"),
    "-rec-rgr": ("rec", "rgr"),
}


def variants(cfg: TrainConfig) -> dict[str, TrainConfig]:
    """name -> config with the variant's terms switched off (variants that would switch off
    nothing the config has on, or every term, are skipped; ``full`` is always there)."""
    on = {t for t in TERMS if cfg.loss.enabled(t)}
    out = {}
    for name, off in VARIANTS.items():
        dropped = on & set(off)
        if name != "full" and (not dropped or dropped == on):
            continue
        v = copy.deepcopy(cfg)
        for term in dropped:
            setattr(v.loss, term, 0.0)
        out[name] = v
    return out


def run_ablation(cfg: TrainConfig, out_dir: str | Path, split: str | None = None, only: list[str] | None = None,
                 progress: Callable[[str], Any] | None = None,
                 max_frames: int | None = None) -> tuple[dict[str, dict[str, Any]], str]:  # fmt: skip
    """Train and evaluate every variant (on ``max_frames`` frames spread evenly over the
    split, all when None), next to the mean-pose baseline; returns (results by name, table)."""
    out_dir = Path(out_dir)
    split = split or cfg.data.eval_split
    results: dict[str, dict[str, Any]] = {"mean pose": evaluate_mean(cfg, split, max_frames)}
    for name, v in variants(cfg).items():
        if only and name not in only:
            continue
        v.output.dir = str(out_dir / name.replace("-", "no_", 1).replace("-", "_no_"))
        if progress:
            progress(name)
        ckpt = train(v)
        results[name] = evaluate(ckpt, split=split, max_frames=max_frames)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_atomic(out_dir / "ablation.json", json.dumps(results, indent=1))
    return results, format_table(results)
