"""Evaluation of a checkpoint (or of the mean-pose baseline) on a dataset split.

Metrics (means over frames; a frame's value is the mean over its joints or entries):

* MPJPE: mean distance over the SMPL-24 subset of joints (template.smpl24_index), both
  skeletons translated to put the pelvis at the origin, mm; PA-MPJPE after a similarity
  Procrustes alignment of each prediction to its ground truth, mm. Per-group MPJPE over
  the same pelvis-aligned joints, split into three groups of 8 that partition the 24 (so
  their mean is MPJPE): arms (shoulders, elbows, wrists, hands), legs (hips, knees,
  ankles, feet), torso/head (pelvis, spine1-3, neck, collars, head).
* MPVPE: mean distance over all template vertices, pelvis-aligned, mm (ground-truth
  vertices are the template posed with the ground-truth pose and shape).
* Rotation errors, degrees, geodesic ``angle(R_pred^T R_gt)`` of each joint's LOCAL
  rotation matrix (relative to its parent): root orientation (joint 0, root rotation in
  camera axes); the 23 SMPL-24 body joints other than the pelvis (template.smpl24_index
  without the pelvis); the 28 finger joints (thumb, index, middle, ring, pinky); all 57
  non-root joints. ``body23_rot_deg_by_joint``: the body-23 error of each of those joints
  (name -> degrees; their mean is ``body23_rot_deg``): which joints a model gets wrong, e.g.
  on motion from another source.
* Shape: mean squared error per coefficient of beta, over the first 10 and over all 50
  coefficients, ``mean_k (beta_pred_k - beta_gt_k)^2`` (unitless; the mean-shape
  prediction beta = 0 scores the mean square of the true coefficients, ~1 for unit-variance
  identity banks).
* MSE(theta, beta): squared L2 norm of the difference of [theta (58 x 3 axis-angle, root
  in camera axes), beta (50)], i.e. summed over the 224 entries.
* Part segmentation: the predicted body rendered with the renderer's hard mode on the
  ``render_res`` grid against the input's part labels reduced to that grid (majority per
  block): pixel accuracy and mean F1 over the classes (background included) of the 14
  coarse DensePose parts and of 6 UP-3D-style parts (head, torso, left/right arm,
  left/right leg; hands in the arms, feet in the legs); foreground accuracy and F1.

``max_frames`` evaluates ``round(linspace(0, n - 1, max_frames))``: frames evenly spread
over the whole split (in shard order), not its first frames.

``corrupt="densepose"`` evaluates on the split's frames corrupted by the DensePose-like model
(:mod:`mocagen.train.corrupt`, its default parameters, from ``corrupt_seed`` and the frame index
alone: the same frames for every checkpoint); the targets and the part labels the segmentation
scores compare against stay the clean ones. The result names it: ``corrupt`` {model, seed, params}.

The mean-pose baseline (``evaluate_mean``) predicts the regressor's mean parameters for
every frame: the mean rotation of each joint (identity; the root upright and facing the
camera), beta = 0, and the ground-truth camera, so that its segmentation scores measure
its pose and shape alone (the 3-D metrics do not depend on the camera).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from mocagen.body.skeleton import SMPL24_NAMES
from mocagen.errors import InputFileError, RecipeError, ShardError, require
from mocagen.files import json_loads, read_regular
from mocagen.geometry.rotations import matrix_to_axis_angle
from mocagen.shards.reader import open_dataset
from mocagen.train.body_torch import BodyModel
from mocagen.train.config import TrainConfig, load_config
from mocagen.train.corrupt import CorruptionParams
from mocagen.train.data import worker_errors
from mocagen.train.fliptest import predictor
from mocagen.train.losses import posed
from mocagen.train.model import NUM_BETAS, NUM_JOINTS, POSE_READERS, Regressor
from mocagen.train.render_torch import SoftRenderer
from mocagen.train.rotations_torch import rot6d_to_matrix
from mocagen.train.trainer import (
    build_parts,
    load_checkpoint,
    load_run_template,
    load_weights,
    make_loader,
    pick_device,
)

torch: Any = require("torch", "train", "the DenseRaC trainer")

# DensePose part 0..24 -> 14 coarse parts (dp_masks order, 0 = background).
COARSE14 = np.array([0, 1, 1, 2, 3, 4, 5, 6, 7, 6, 7, 8, 9, 8, 9, 10, 11, 10, 11, 12, 13, 12, 13, 14, 14])
# -> 6 parts: 1 head, 2 torso, 3 left arm, 4 right arm, 5 left leg, 6 right leg.
UP6 = np.array([0, 2, 2, 4, 3, 5, 6, 6, 5, 6, 5, 6, 5, 6, 5, 3, 4, 3, 4, 3, 4, 3, 4, 1, 1])
# Positions in the SMPL-24 order of each joint group of the per-group MPJPE (8 + 8 + 8 = 24).
_GROUP_JOINTS = {
    "arms": ("shoulder", "elbow", "wrist", "hand"),
    "legs": ("hip", "knee", "ankle", "foot"),
    "torso": ("pelvis", "spine1", "spine2", "spine3", "neck", "collar", "head"),
}
JOINT_GROUPS: dict[str, np.ndarray] = {
    g: np.array([i for i, n in enumerate(SMPL24_NAMES) if n.removeprefix("left_").removeprefix("right_") in names])
    for g, names in _GROUP_JOINTS.items()
}
_FINGER_WORDS = ("thumb", "index", "middle", "ring", "pinky")

# Reported metrics, in table order; curve.csv has one column each.
METRICS = ["mpjpe_mm", "pa_mpjpe_mm", "mpvpe_mm", "mpjpe_arms_mm", "mpjpe_legs_mm", "mpjpe_torso_mm",
           "root_orient_deg", "body23_rot_deg", "finger_rot_deg", "rot57_deg", "beta10_mse", "beta50_mse",
           "mse_theta_beta", "coarse14_acc", "coarse14_f1", "up6_acc", "up6_f1", "fg_acc", "fg_f1"]  # fmt: skip


def body_joint_indices(template: Any) -> np.ndarray:
    """(23,) our indices of the SMPL-24 joints other than the pelvis."""
    return np.asarray(template.smpl24_index, np.int64)[1:]


def finger_joint_indices(template: Any) -> np.ndarray:
    """(28,) our indices of the finger joints (names with thumb/index/middle/ring/pinky)."""
    names = [n.removeprefix("left_").removeprefix("right_") for n in template.joint_names]
    return np.array([i for i, n in enumerate(names) if n.startswith(_FINGER_WORDS)], np.int64)


def geodesic_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle of ``a^T b`` for rotation matrices (..., 3, 3) -> (...), degrees (atan2: exact near 0 and 180)."""
    r = np.swapaxes(a, -1, -2) @ b
    cos = (np.trace(r, axis1=-2, axis2=-1) - 1.0) / 2.0
    w = np.stack([r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]], -1)
    return np.degrees(np.arctan2(np.linalg.norm(w, axis=-1) / 2.0, cos))


def sample_indices(n: int, max_frames: int | None) -> np.ndarray:
    """Frame indices evaluated: all ``n``, or ``max_frames`` spread evenly over ``[0, n - 1]``."""
    if max_frames is None or max_frames >= n:
        return np.arange(n)
    if max_frames < 1:
        raise RecipeError(f"--max-frames: expected a count >= 1, found {max_frames}")
    return np.unique(np.linspace(0, n - 1, max_frames).round().astype(np.int64))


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


def config_from_json(text: str, overrides: dict[str, Any] | None = None, source: str = "config.json") -> TrainConfig:
    """The TrainConfig of a run's resolved config (``config.json`` or a checkpoint's), plus overrides."""
    raw = _config_object(text, source)
    flat = {f"{sec}.{k}": v for sec, d in raw.items() if isinstance(d, dict) for k, v in d.items()}
    flat["device"] = raw.get("device", "auto")
    known = {f"{sec}.{k}" for sec, d in TrainConfig().to_dict().items() if isinstance(d, dict) for k in d}
    flat = {k: v for k, v in flat.items() if k in known or k == "device"}  # keys of an older/newer trainer
    flat.update(overrides or {})
    return load_config(None, flat, source)


def _plan_hash(dataset: str | Path) -> str | None:
    try:
        doc = json_loads(read_regular(Path(dataset) / "manifest.json"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    h = doc.get("plan_hash") if isinstance(doc, dict) else None
    return h if isinstance(h, str) else None


def dataset_tag(dataset: str | Path | None, trained_on: str | Path | None) -> str:
    """The suffix of a run's metrics and curve files evaluated on ``dataset``: "" for the data
    the run trained on (the same plan hash in its manifest, or the same folder when a hash is
    missing), else ``-on-NAME-HASH`` (the folder's name, the first 8 digits of its plan hash),
    so that evaluating a run on other data neither overwrites its own files nor those of
    another dataset of the same name."""
    if dataset is None:
        return ""
    mine, theirs = _plan_hash(dataset), _plan_hash(trained_on) if trained_on is not None else None
    if (mine is not None and mine == theirs) or (
            trained_on is not None and (mine is None or theirs is None) and Path(dataset).resolve() == Path(trained_on).resolve()):  # fmt: skip
        return ""
    return f"-on-{Path(dataset).resolve().name}" + (f"-{mine[:8]}" if mine else "")


def _config_object(text: str, source: str) -> dict[str, Any]:
    """A run's resolved config as a JSON object of sections, else one InputFileError naming ``source``."""
    try:
        raw = json_loads(text)
    except json.JSONDecodeError as exc:
        raise InputFileError(source, f"{exc.lineno}:{exc.colno}", "the run's resolved config as JSON", exc.msg) from None
    if not isinstance(raw, dict):
        raise InputFileError(source, None, "a JSON object of config sections", type(raw).__name__)
    for sec, d in raw.items():
        if sec != "device" and not isinstance(d, dict):
            raise InputFileError(source, sec, "a section (a JSON object of keys)", repr(d)[:40])
    return raw


def trained_dataset(config_json: str, source: str = "config.json") -> str | None:
    """The ``data.dataset`` a run's config names (as written at training time)."""
    data = _config_object(config_json, source).get("data", {})
    return data.get("dataset") if isinstance(data, dict) else None


# test-time corruptions of ``evaluate(corrupt=NAME)``: name -> parameters
CORRUPTIONS: dict[str, CorruptionParams] = {"densepose": CorruptionParams()}


def evaluate(ckpt: str | Path, dataset: str | None = None, split: str = "test", batch_size: int | None = None,
             max_frames: int | None = None, corrupt: str | None = None, corrupt_seed: int = 0,
             flip_test: bool | None = None, pose_reader: str | None = None) -> dict[str, Any]:  # fmt: skip
    """Metrics of checkpoint ``ckpt`` on ``dataset`` (default: the one it was trained on);
    ``corrupt``: a name of CORRUPTIONS, the frames corrupted from ``corrupt_seed``;
    ``flip_test``: average with the mirrored prediction (default: the checkpoint's
    ``model.flip_test``); ``pose_reader``: regressor | stats | mean, where the joint rotations
    come from (default: the checkpoint's ``model.pose_reader``; stats and mean need a checkpoint
    trained with the second reader)."""
    if corrupt is not None and corrupt not in CORRUPTIONS:
        raise RecipeError(f"--corrupt: expected one of {', '.join(CORRUPTIONS)}, found {corrupt!r}")
    params = CORRUPTIONS[corrupt] if corrupt is not None else None
    state = load_checkpoint(ckpt)
    overrides: dict[str, Any] = {}
    if dataset is not None:
        overrides["data.dataset"] = str(dataset)
    if batch_size is not None:
        overrides["data.batch_size"] = batch_size
    if flip_test is not None:
        overrides["model.flip_test"] = bool(flip_test)
    trained_on = trained_dataset(state["config_json"])
    cfg = config_from_json(state["config_json"], overrides, str(ckpt))
    reader = checked_pose_reader(cfg, pose_reader, ckpt)
    template, loader, ds, idx = _prepare(cfg, split, max_frames, params, corrupt_seed)
    width = ds.split.image_size[1]
    p = build_parts(cfg, template, width)
    load_weights(p.model, state, "model", ckpt)
    p.model.eval()
    p.model.pose_reader = reader
    net = predictor(p.model, template, width, cfg.model.flip_test)
    out = _run(cfg, template, loader, p.body, p.device, lambda b: net(b["image"]))
    out.update(_extras(ds, idx), split=split, checkpoint=str(ckpt), step=int(state["step"]),
               flip_test=bool(cfg.model.flip_test), dataset=str(cfg.data.dataset), trained_on=trained_on,
               pose_reader=p.model.pose_reader)  # fmt: skip
    if params is not None:
        out["corrupt"] = {"model": corrupt, "seed": int(corrupt_seed), "params": dataclasses.asdict(params)}
    return out


def checked_pose_reader(cfg: TrainConfig, pose_reader: str | None, ckpt: str | Path) -> str:
    """The pose reader ``--pose-reader`` asks of checkpoint ``ckpt`` (default: its
    ``model.pose_reader``); RecipeError when it is not one of POSE_READERS, or asks for the
    second reader of a checkpoint trained without it."""
    if pose_reader is not None and pose_reader not in POSE_READERS:
        raise RecipeError(f"--pose-reader: expected one of {', '.join(POSE_READERS)}, found {pose_reader!r}")
    if pose_reader not in (None, "regressor") and cfg.model.pose_reader == "regressor":
        raise RecipeError(f"{ckpt}: --pose-reader {pose_reader}: the checkpoint has no second pose reader "
                          "(it was trained with model.pose_reader: regressor)")  # fmt: skip
    return pose_reader or cfg.model.pose_reader


def evaluate_mean(cfg: TrainConfig, split: str = "test", max_frames: int | None = None) -> dict[str, Any]:
    """Metrics of the mean-pose baseline (no checkpoint) on ``cfg.data.dataset``: see the module docstring."""
    template, loader, ds, idx = _prepare(cfg, split, max_frames)
    device = pick_device(cfg.device)
    body = BodyModel(template).to(device)
    mean = Regressor(1, iterations=1, hidden=1).mean_params.to(device)
    rot = rot6d_to_matrix(mean[: NUM_JOINTS * 6].reshape(NUM_JOINTS, 6))
    beta = mean[NUM_JOINTS * 6 : NUM_JOINTS * 6 + NUM_BETAS]

    def predict(b: dict[str, Any]) -> dict[str, Any]:
        B = len(b["image"])
        return {"rotmat": rot.expand(B, -1, -1, -1), "beta": beta.expand(B, -1), "cam": b["cam"]}

    out = _run(cfg, template, loader, body, device, predict)
    out.update(_extras(ds, idx), split=split, checkpoint=None, baseline="mean", step=None)
    return out


def _prepare(cfg: TrainConfig, split: str, max_frames: int | None, corrupt: CorruptionParams | None = None,
             corrupt_seed: int = 0) -> tuple[Any, Any, Any, np.ndarray]:  # fmt: skip
    """Template, loader over the evaluated frames, the dataset and the frame indices."""
    splits = open_dataset(cfg.data.dataset)
    if split not in splits.splits:
        raise ShardError(f"{cfg.data.dataset}: no split {split!r}; found {', '.join(splits.splits)}")
    template = load_run_template(cfg, splits[split])
    loader, ds = make_loader(cfg, template, split, None, shuffle=False, corrupt=corrupt, corrupt_seed=corrupt_seed)
    idx = sample_indices(len(ds), max_frames)
    if len(idx) < len(ds):
        loader = torch.utils.data.DataLoader(
            torch.utils.data.Subset(ds, idx.tolist()), batch_size=min(cfg.data.batch_size, len(idx)), shuffle=False,
            num_workers=loader.num_workers, collate_fn=loader.collate_fn,
        )  # fmt: skip
    return template, loader, ds, idx


def _extras(ds: Any, idx: np.ndarray) -> dict[str, Any]:
    out: dict[str, Any] = {"frames": len(idx), "split_frames": len(ds)}
    if len(idx) < len(ds):
        out["frame_indices"] = idx.tolist()
    return out


def _run(cfg: TrainConfig, template: Any, loader: Any, body: Any, device: Any,
         predict: Callable[[dict[str, Any]], dict[str, Any]]) -> dict[str, Any]:  # fmt: skip
    hard = SoftRenderer(template, cfg.data.render_res, _image_width(loader), cfg.render.samples * 4).to(device)
    groups = _joint_sets(template)
    sums: dict[str, float] = {}
    confs = {"coarse14": np.zeros((15, 15), np.int64), "up6": np.zeros((7, 7), np.int64), "fg": np.zeros((2, 2), np.int64)}
    n = 0
    with torch.no_grad():
        for batch in worker_errors(loader):
            batch = {k: v.to(device) for k, v in batch.items()}
            pred = predict(batch)
            for k, v in batch_metrics(pred, batch, body, hard, groups, confs).items():
                sums[k] = sums.get(k, 0.0) + v
            n += len(batch["image"])
    out: dict[str, Any] = {k: v / max(n, 1) for k, v in sums.items()}
    for name, conf in confs.items():
        out[f"{name}_acc"], out[f"{name}_f1"] = seg_scores(conf)
    by_joint = out.get("body23_by_joint", np.zeros(len(groups["body23"])))
    names = [template.joint_names[j] for j in groups["body23"]]
    return {**{k: out[k] for k in METRICS if k in out},
            "body23_rot_deg_by_joint": {n: float(v) for n, v in zip(names, by_joint, strict=True)}}  # fmt: skip


def _image_width(loader: Any) -> int:
    ds = loader.dataset
    ds = getattr(ds, "dataset", ds)  # a Subset
    return int(ds.split.image_size[1])


def _joint_sets(template: Any) -> dict[str, np.ndarray]:
    smpl24 = np.asarray(template.smpl24_index, np.int64)
    return {"smpl24": smpl24, "body23": body_joint_indices(template), "fingers": finger_joint_indices(template)}


def batch_metrics(pred: dict[str, Any], batch: dict[str, Any], body: Any, hard: Any, sets: dict[str, np.ndarray],
                  confs: dict[str, np.ndarray] | None = None) -> dict[str, float]:  # fmt: skip
    """Per-batch SUMS over frames of each frame's metric (see the module docstring).

    pred: rotmat (B, 58, 3, 3), beta (B, 50), cam (B, 3); batch: the loader's tensors;
    sets: joint index sets (``_joint_sets``); confs: confusion matrices updated in place
    (None: no segmentation, ``hard`` unused).
    """
    v, j = posed(body, pred["rotmat"], pred["beta"])
    gv, _ = posed(body, batch["rotmat"], batch["beta"])
    idx = torch.as_tensor(sets["smpl24"], device=j.device)
    pj, gj = j[:, idx].double().cpu().numpy(), batch["joints3d"][:, idx].double().cpu().numpy()
    aligned = procrustes(pj, gj)
    dist = np.linalg.norm(pj - gj, axis=-1)  # (B, 24)
    pr, gr = pred["rotmat"].double().cpu().numpy(), batch["rotmat"].double().cpu().numpy()
    ang = geodesic_deg(pr, gr)  # (B, 58)
    theta = matrix_to_axis_angle(pr)
    dtheta = ((theta - batch["pose"].double().cpu().numpy()) ** 2).sum((1, 2))
    db2 = ((pred["beta"].double() - batch["beta"].double()) ** 2).cpu().numpy()  # (B, 50)
    out = {
        "mpjpe_mm": float(dist.mean(1).sum() * 1000),
        "pa_mpjpe_mm": float(np.linalg.norm(aligned - gj, axis=-1).mean(1).sum() * 1000),
        "mpvpe_mm": float((v - gv).norm(dim=-1).mean(1).sum() * 1000),
        "root_orient_deg": float(ang[:, 0].sum()),
        "body23_rot_deg": float(ang[:, sets["body23"]].mean(1).sum()),
        "finger_rot_deg": float(ang[:, sets["fingers"]].mean(1).sum()),
        "rot57_deg": float(ang[:, 1:].mean(1).sum()),
        "body23_by_joint": ang[:, sets["body23"]].sum(0),  # (23,) sums: _run names them
        "beta10_mse": float(db2[:, :10].mean(1).sum()),
        "beta50_mse": float(db2.mean(1).sum()),
        "mse_theta_beta": float((dtheta + db2.sum(1)).sum()),
    }
    for g, pos in JOINT_GROUPS.items():
        out[f"mpjpe_{g}_mm"] = float(dist[:, pos].mean(1).sum() * 1000)
    if confs is not None:
        labels = hard.hard(v, pred["cam"])["I"].cpu().numpy()
        gt = batch["gt_parts"].argmax(1).cpu().numpy()
        for name, table in (("coarse14", COARSE14), ("up6", UP6), ("fg", (np.arange(25) > 0).astype(np.int64))):
            confs[name] += confusion(table[labels], table[gt], len(confs[name]))
    return out


def format_table(results: dict[str, dict[str, Any]], per_joint: bool = False) -> str:
    """Metrics of one or more runs side by side (columns = runs); ``per_joint``: then the
    body-23 rotation error of each joint (``body23_rot_deg_by_joint``), in degrees."""
    names = list(results)
    rows = {k: {n: results[n].get(k, float("nan")) for n in names} for k in [*METRICS, "frames"]}
    if per_joint:
        joints = next((list(r["body23_rot_deg_by_joint"]) for r in results.values() if "body23_rot_deg_by_joint" in r), [])
        for j in joints:
            rows[f"{j}_deg"] = {n: results[n].get("body23_rot_deg_by_joint", {}).get(j, float("nan")) for n in names}
    width = max(12, *(len(n) for n in names))
    key_w = max(16, *(len(k) + 1 for k in rows))
    lines = ["metric".ljust(key_w) + "".join(n.rjust(width + 1) for n in names)]
    for k, row in rows.items():
        cells = []
        for n in names:
            v = row[n]
            cells.append((f"{v:.1f}" if k.endswith(("_mm", "_deg")) else f"{v:.3f}" if isinstance(v, float) else str(v)).rjust(width + 1))
        lines.append(k.ljust(key_w) + "".join(cells))
    return "\n".join(lines)
