"""Ablation runner: train the paper's loss combinations with one config and evaluate each.

Variants: ``full`` (every term of the config on), then each of L_rpj, L_msk, L_adv, L_rec,
L_rgr dropped in turn (``-rpj`` ...), the way DenseRaC's ablation table drops terms one at a
time. Each variant trains into ``OUT/<variant>``; results go to ``OUT/ablation.json``.
"""

from __future__ import annotations

import copy
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from mocagen.train.config import TrainConfig
from mocagen.train.evaluate import evaluate, format_table
from mocagen.train.losses import TERMS
from mocagen.train.trainer import train


def variants(cfg: TrainConfig) -> dict[str, TrainConfig]:
    out = {"full": copy.deepcopy(cfg)}
    for term in TERMS:
        if cfg.loss.enabled(term):
            v = copy.deepcopy(cfg)
            setattr(v.loss, term, 0.0)
            out[f"-{term}"] = v
    return out


def run_ablation(cfg: TrainConfig, out_dir: str | Path, split: str | None = None, only: list[str] | None = None,
                 progress: Callable[[str], Any] | None = None) -> tuple[dict[str, dict[str, Any]], str]:  # fmt: skip
    """Train and evaluate every variant; returns (results by variant, side-by-side table)."""
    out_dir = Path(out_dir)
    results: dict[str, dict[str, Any]] = {}
    for name, v in variants(cfg).items():
        if only and name not in only:
            continue
        v.output.dir = str(out_dir / name.replace("-", "no_"))
        if progress:
            progress(name)
        ckpt = train(v)
        results[name] = evaluate(ckpt, split=split or cfg.data.eval_split)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "ablation.json").write_text(json.dumps(results, indent=1))
    return results, format_table(results)
