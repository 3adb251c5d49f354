"""Learning curves of a run: every ``ckpt-STEP.pt`` evaluated on a split, and the plots.

``evaluate_curve(RUN)`` writes, next to ``losses.csv``:

* ``curve-SPLIT.csv``: one row per step checkpoint: ``step``, every metric of
  :data:`mocagen.train.evaluate.METRICS`, ``frames``;
* ``curve-SPLIT.json``: the same rows in full, the split, ``max_frames`` and, when asked
  for, the mean-pose baseline row;
* ``curve-SPLIT.png``: the test metrics against step (joint errors, per-group MPJPE,
  rotation errors, shape errors), the baseline as dashed lines;
* ``losses.png``: every column of ``losses.csv`` against step (raw and a running mean).

Plots use matplotlib's Agg canvas through the object API (no pyplot, no global backend),
imported only when a plot is drawn.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from mocagen.errors import ShardError, require
from mocagen.files import write_atomic
from mocagen.train.evaluate import METRICS, config_from_json, dataset_tag, evaluate, evaluate_mean
from mocagen.train.trainer import load_checkpoint, step_checkpoints

PANELS = [
    ("joint and vertex error (mm)", ["mpjpe_mm", "pa_mpjpe_mm", "mpvpe_mm"]),
    ("MPJPE per joint group (mm)", ["mpjpe_arms_mm", "mpjpe_legs_mm", "mpjpe_torso_mm"]),
    ("rotation error (deg, geodesic)", ["root_orient_deg", "body23_rot_deg", "finger_rot_deg"]),
    ("shape error (MSE per coefficient)", ["beta10_mse", "beta50_mse"]),
]
_NOT_LOSSES = ("step", "epoch", "seconds")


def evaluate_curve(run_dir: str | Path, dataset: str | None = None, split: str = "test", batch_size: int | None = None,
                   max_frames: int | None = None, baseline: bool = False,
                   progress: Callable[[int], Any] | None = None, flip_test: bool | None = None) -> dict[str, Any]:  # fmt: skip
    """Evaluate each ``ckpt-STEP.pt`` of ``run_dir`` (``flip_test``: as ``evaluate``'s); write the CSV, JSON and PNGs; returns
    ``{"rows": [metrics by step], "baseline": metrics or None, "files": [paths written]}``."""
    run_dir = Path(run_dir)
    ckpts = step_checkpoints(run_dir)
    if not ckpts:
        raise ShardError(f"{run_dir}: expected ckpt-STEP.pt checkpoints written by 'mocagen train', found none")
    rows = []
    for step, path in ckpts:
        if progress is not None:
            progress(step)
        rows.append(evaluate(path, dataset, split, batch_size, max_frames, flip_test=flip_test))
    base = None
    if baseline:
        overrides: dict[str, Any] = {"data.dataset": str(dataset)} if dataset is not None else {}
        if batch_size is not None:
            overrides["data.batch_size"] = batch_size
        cfg = config_from_json(load_checkpoint(ckpts[0][1])["config_json"], overrides, str(ckpts[0][1]))
        base = evaluate_mean(cfg, split, max_frames)
    stem = run_dir / f"curve-{split}{dataset_tag(dataset, rows[0]['trained_on'])}"
    files = [stem.with_suffix(".csv"), stem.with_suffix(".json"), stem.with_suffix(".png")]
    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=["step", *METRICS, "frames"], extrasaction="ignore")
    w.writeheader()
    w.writerows(rows)
    write_atomic(files[0], buf.getvalue())
    doc = {"run": str(run_dir), "split": split, "max_frames": max_frames, "checkpoints": rows, "baseline": base}
    write_atomic(files[1], json.dumps(doc, indent=1))
    plot_curve(rows, base, files[2], f"{run_dir.name}: {split} split, {rows[-1]['frames']} frames")
    if (run_dir / "losses.csv").exists():
        files.append(run_dir / "losses.png")
        plot_losses(run_dir / "losses.csv", files[-1])
    return {"rows": rows, "baseline": base, "files": [str(f) for f in files]}


def _figure(rows: int, cols: int) -> Any:
    require("matplotlib", "train", "the learning-curve plots")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5.0 * cols, 3.6 * rows), layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.subplots(rows, cols, squeeze=False)


def plot_curve(rows: list[dict[str, Any]], baseline: dict[str, Any] | None, path: str | Path, title: str = "") -> None:
    """Metrics against step, one panel per group of :data:`PANELS`; the baseline dashed in the same colour."""
    fig, axes = _figure(2, 2)
    steps = [r["step"] for r in rows]
    for ax, (name, keys) in zip(axes.ravel(), PANELS, strict=True):
        for i, k in enumerate(keys):
            color = f"C{i}"
            ax.plot(steps, [r[k] for r in rows], "o-", color=color, label=k, markersize=3)
            if baseline is not None:
                ax.axhline(baseline[k], color=color, linestyle="--", linewidth=1, label=f"{k} (mean pose)")
        ax.set_title(name)
        ax.set_xlabel("step")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    if title:
        fig.suptitle(title)
    fig.savefig(path, dpi=100)


def plot_losses(csv_path: str | Path, path: str | Path) -> None:
    """Every loss column of ``losses.csv`` against step: raw (faint) and a running mean."""
    with open(csv_path, newline="") as fh:
        table = list(csv.DictReader(fh))
    if not table:
        raise ShardError(f"{csv_path}: expected logged steps, found only a header")
    columns = [c for c in table[0] if c not in _NOT_LOSSES]
    cols = min(3, max(len(columns), 1))
    fig, axes = _figure(-(-len(columns) // cols), cols)
    step = np.array([float(r["step"]) for r in table])
    for ax, c in zip(axes.ravel(), columns, strict=False):
        y = np.array([_number(r.get(c)) for r in table])
        ok = np.isfinite(y)
        win = max(1, int(ok.sum()) // 50)
        ax.plot(step[ok], y[ok], color="C0", alpha=0.3 if win > 1 else 1.0, linewidth=0.8)
        if win > 1:
            smooth = np.convolve(y[ok], np.ones(win) / win, mode="valid")
            ax.plot(step[ok][win - 1 :], smooth, color="C0", linewidth=1.5)
        if ok.any() and (y[ok] > 0).all():
            ax.set_yscale("log")
        ax.set_title(c)
        ax.set_xlabel("step")
        ax.grid(alpha=0.3)
    for ax in axes.ravel()[len(columns) :]:
        ax.set_visible(False)
    fig.suptitle(f"{Path(csv_path).parent.name}: training losses")
    fig.savefig(path, dpi=100)


def _number(v: str | None) -> float:
    try:
        return float(v) if v not in (None, "") else float("nan")
    except ValueError:
        return float("nan")
