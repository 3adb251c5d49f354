"""Evaluation of a checkpoint on a dataset split.

Metrics (means over frames):

* MPJPE: mean distance over the SMPL-24 subset of joints (template.smpl24_index), both
  skeletons translated to put the pelvis at the origin, mm; PA-MPJPE after a similarity
  Procrustes alignment of each prediction to its ground truth, mm.
* MPVPE: mean distance over all template vertices, pelvis-aligned, mm (ground-truth
  vertices are the template posed with the ground-truth pose and shape).
* MSE(theta, beta): squared L2 norm of the difference of [theta (58 x 3 axis-angle, root
  in camera axes), beta (50)], i.e. summed over the 224 entries.
* Part segmentation: the predicted body rendered with the renderer's hard mode on the
  ``render_res`` grid against the input's part labels reduced to that grid (majority per
  block): pixel accuracy and mean F1 over the classes (background included) of the 14
  coarse DensePose parts and of 6 UP-3D-style parts (head, torso, left/right arm,
  left/right leg; hands in the arms, feet in the legs); foreground accuracy and F1.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from mocagen.body.rotations import matrix_to_axis_angle
from mocagen.errors import require
from mocagen.shards.reader import open_dataset
from mocagen.train.config import TrainConfig, load_config
from mocagen.train.losses import posed
from mocagen.train.render_torch import SoftRenderer
from mocagen.train.trainer import build_parts, load_checkpoint, load_run_template, make_loader

torch: Any = require("torch", "train", "the DenseRaC trainer")

# DensePose part 0..24 -> 14 coarse parts (dp_masks order, 0 = background).
COARSE14 = np.array([0, 1, 1, 2, 3, 4, 5, 6, 7, 6, 7, 8, 9, 8, 9, 10, 11, 10, 11, 12, 13, 12, 13, 14, 14])
# -> 6 parts: 1 head, 2 torso, 3 left arm, 4 right arm, 5 left leg, 6 right leg.
UP6 = np.array([0, 2, 2, 4, 3, 5, 6, 6, 5, 6, 5, 6, 5, 6, 5, 3, 4, 3, 4, 3, 4, 3, 4, 1, 1])


def procrustes(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Similarity-align pred (B, N, 3) to gt (B, N, 3); returns the aligned pred."""
    mp, mg = pred.mean(1, keepdims=True), gt.mean(1, keepdims=True)
    p, g = pred - mp, gt - mg
    U, S, Vt = np.linalg.svd(np.einsum("bni,bnj->bij", p, g))
    d = np.sign(np.linalg.det(np.einsum("bij,bjk->bik", U, Vt)))
    D = np.ones_like(S)
    D[:, -1] = d
    R = np.einsum("bij,bj,bjk->bki", U, D, Vt)  # maps p onto g: g ~ s R p
    scale = (S * D).sum(1) / (p**2).sum((1, 2))
    return scale[:, None, None] * np.einsum("bij,bnj->bni", R, p) + mg


def confusion(pred: np.ndarray, gt: np.ndarray, classes: int) -> np.ndarray:
    return np.bincount(gt.ravel() * classes + pred.ravel(), minlength=classes * classes).reshape(classes, classes)


def seg_scores(conf: np.ndarray) -> tuple[float, float]:
    """Pixel accuracy and mean F1 over classes that occur in the ground truth or prediction."""
    tp = np.diag(conf).astype(np.float64)
    fp, fn = conf.sum(0) - tp, conf.sum(1) - tp
    seen = (tp + fp + fn) > 0
    f1 = 2 * tp / np.maximum(2 * tp + fp + fn, 1)
    return float(tp.sum() / max(conf.sum(), 1)), float(f1[seen].mean()) if seen.any() else 0.0


def evaluate(ckpt: str | Path, dataset: str | None = None, split: str = "test", batch_size: int | None = None,
             max_frames: int | None = None) -> dict[str, Any]:  # fmt: skip
    """Metrics of checkpoint ``ckpt`` on ``dataset`` (default: the one it was trained on)."""
    state = load_checkpoint(ckpt)
    raw = json.loads(state["config_json"])
    overrides = {f"{sec}.{k}": v for sec, d in raw.items() if isinstance(d, dict) for k, v in d.items()}
    overrides["device"] = raw.get("device", "auto")
    if dataset is not None:
        overrides["data.dataset"] = str(dataset)
    if batch_size is not None:
        overrides["data.batch_size"] = batch_size
    cfg: TrainConfig = load_config(None, overrides)
    template = load_run_template(cfg, open_dataset(cfg.data.dataset)[split])
    loader, ds = make_loader(cfg, template, split, None, shuffle=False)
    p = build_parts(cfg, template, ds.split.image_size[1])
    p.model.load_state_dict(state["model"])
    p.model.eval()
    hard = SoftRenderer(template, cfg.data.render_res, ds.split.image_size[1], cfg.render.samples * 4).to(p.device)
    sums: dict[str, float] = {}
    confs = {"coarse14": np.zeros((15, 15), np.int64), "up6": np.zeros((7, 7), np.int64), "fg": np.zeros((2, 2), np.int64)}
    n = 0
    with torch.no_grad():
        for batch in loader:
            batch = {k: v.to(p.device) for k, v in batch.items()}
            m = _batch_metrics(p, hard, template, batch, confs)
            for k, v in m.items():
                sums[k] = sums.get(k, 0.0) + v
            n += len(batch["image"])
            if max_frames is not None and n >= max_frames:
                break
    out: dict[str, Any] = {k: v / max(n, 1) for k, v in sums.items()}
    for name, conf in confs.items():
        out[f"{name}_acc"], out[f"{name}_f1"] = seg_scores(conf)
    out.update(frames=n, split=split, checkpoint=str(ckpt), step=int(state["step"]))
    return out


def _batch_metrics(p: Any, hard: Any, template: Any, batch: dict[str, Any], confs: dict[str, np.ndarray]) -> dict[str, float]:
    pred = p.model(batch["image"])
    v, j = posed(p.body, pred["rotmat"], pred["beta"])
    gv, _ = posed(p.body, batch["rotmat"], batch["beta"])
    idx = torch.as_tensor(np.asarray(template.smpl24_index), device=j.device)
    pj, gj = j[:, idx].cpu().numpy(), batch["joints3d"][:, idx].cpu().numpy()
    aligned = procrustes(pj.astype(np.float64), gj.astype(np.float64))
    theta = matrix_to_axis_angle(pred["rotmat"].cpu().numpy().astype(np.float64))
    dtheta = ((theta - batch["pose"].cpu().numpy()) ** 2).sum((1, 2))
    dbeta = ((pred["beta"] - batch["beta"]) ** 2).sum(1).cpu().numpy()
    labels = hard.hard(v, pred["cam"])["I"].cpu().numpy()
    gt = batch["gt_parts"].argmax(1).cpu().numpy()
    for name, table in (("coarse14", COARSE14), ("up6", UP6), ("fg", (np.arange(25) > 0).astype(np.int64))):
        confs[name] += confusion(table[labels], table[gt], len(confs[name]))
    return {
        "mpjpe_mm": float(np.linalg.norm(pj - gj, axis=-1).mean(1).sum() * 1000),
        "pa_mpjpe_mm": float(np.linalg.norm(aligned - gj, axis=-1).mean(1).sum() * 1000),
        "mpvpe_mm": float((v - gv).norm(dim=-1).mean(1).sum() * 1000),
        "mse_theta_beta": float((dtheta + dbeta).sum()),
    }


def format_table(results: dict[str, dict[str, Any]]) -> str:
    """Metrics of one or more runs side by side (columns = runs)."""
    keys = ["mpjpe_mm", "pa_mpjpe_mm", "mpvpe_mm", "mse_theta_beta", "coarse14_acc", "coarse14_f1",
            "up6_acc", "up6_f1", "fg_acc", "fg_f1", "frames"]  # fmt: skip
    names = list(results)
    width = max(12, *(len(n) for n in names))
    lines = ["metric".ljust(16) + "".join(n.rjust(width + 1) for n in names)]
    for k in keys:
        cells = []
        for n in names:
            v = results[n].get(k, float("nan"))
            cells.append((f"{v:.1f}" if k.endswith("_mm") else f"{v:.3f}" if isinstance(v, float) else str(v)).rjust(width + 1))
        lines.append(k.ljust(16) + "".join(cells))
    return "\n".join(lines)
