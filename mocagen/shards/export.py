"""Export a split for existing trainers: a SPIN-style ``.npz`` and DensePose-convention IUV PNGs.

``export_spin(dataset_dir, dest, split)`` writes ``dest/{split}.npz`` and
``dest/iuv/{split}/{index:07d}.png``. numpy + h5py + OpenCV only.

npz keys (N frames; SPIN's names and conventions, ../shared/docs/CONVENTIONS.md):

* ``imgname`` (N,) str: PNG path relative to ``dest``; the PNG is the stored frame, IUV
  array channel 0 = I, 1 = U*255, 2 = V*255 written with cv2.imwrite (on disk R = V, G = U, B = I).
* ``center`` (N, 2) px: centre of the foreground bounding box; ``scale`` (N,) =
  1.2 * max(box side) / 200 (frames without foreground: image centre, side = image side).
* ``part`` (N, 24, 3): SMPL-24-order joints (template.smpl24_index) x, y px + visibility.
* ``S`` (N, 24, 4): the same joints in the camera frame, metres, pelvis-centred, confidence 1.
* ``pose`` (N, 72): SMPL-24 kinematic-tree rotations derived from our 58-joint pose (each
  SMPL joint's global rotation relative to its SMPL parent's; the root in camera axes);
  ``shape`` (N, 10): our first 10 shape coefficients. Our body is not SMPL, so
  ``has_smpl`` is 0: trainers must not use pose/shape as SMPL supervision.
* ``gender`` (N,) 'n' (neutral).
* Native extras: ``pose58`` (N, 58, 3) axis-angle with the root in camera axes,
  ``shape50`` (N, 50), ``weak_persp`` (N, 3), ``joints2d58`` (N, 58, 3) px + visibility,
  ``sequence_id``, ``identity_id`` (N,) str, ``frame_index`` (N,).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from mocagen.body.skeleton import PARENTS, SMPL24_INDEX
from mocagen.errors import ShardError
from mocagen.files import atomic_path
from mocagen.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle
from mocagen.shards.reader import open_dataset

SMPL24_PARENTS = np.array([-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21])
PELVIS = 1
_FIELDS = ("iuv", "pose", "shape", "R", "joints2d", "joints_vis", "joints3d_cam", "weak_persp", "frame_index")


def global_rotations(pose: np.ndarray, parents: np.ndarray = PARENTS) -> np.ndarray:
    """Local axis-angle (N, J, 3) -> global rotation matrices (N, J, 3, 3)."""
    local = axis_angle_to_matrix(np.asarray(pose, np.float64))
    out = np.empty_like(local)
    for j, p in enumerate(parents):
        out[:, j] = local[:, j] if p < 0 else out[:, p] @ local[:, j]
    return out


def smpl24_pose(pose_cam: np.ndarray) -> np.ndarray:
    """Our pose (N, 58, 3), root in camera axes -> SMPL-24 local axis-angle (N, 72)."""
    G = global_rotations(pose_cam)[:, SMPL24_INDEX]  # (N, 24, 3, 3)
    local = G.copy()
    par = SMPL24_PARENTS[1:]
    local[:, 1:] = np.swapaxes(G[:, par], -1, -2) @ G[:, 1:]
    return matrix_to_axis_angle(local).reshape(len(pose_cam), 72)


def foreground_box(labels: np.ndarray) -> tuple[np.ndarray, float]:
    """Part labels (H, W) -> bbox centre (2,) px and SPIN scale."""
    ys, xs = np.nonzero(labels)
    H, W = labels.shape
    if len(xs) == 0:
        return np.array([(W - 1) / 2, (H - 1) / 2]), max(H, W) / 200.0
    x0, x1, y0, y1 = xs.min(), xs.max(), ys.min(), ys.max()
    side = max(x1 - x0 + 1, y1 - y0 + 1)
    return np.array([(x0 + x1) / 2.0, (y0 + y1) / 2.0]), 1.2 * side / 200.0


def _camera_root(pose: np.ndarray, R: np.ndarray) -> np.ndarray:
    out = pose.astype(np.float64).copy()
    out[:, 0] = matrix_to_axis_angle(R.astype(np.float64) @ axis_angle_to_matrix(out[:, 0]))
    return out


def export_spin(dataset: str | os.PathLike[str], dest: str | os.PathLike[str], split: str = "test",
                limit: int | None = None, progress: Callable[[int], Any] | None = None) -> Path:  # fmt: skip
    """Write ``dest/{split}.npz`` and the IUV PNGs; returns the npz path."""
    sp = open_dataset(dataset)[split]
    dest = Path(dest)
    img_dir = dest / "iuv" / split
    img_dir.mkdir(parents=True, exist_ok=True)
    cols: dict[str, list[Any]] = {}
    done = 0
    written: set[str] = set()
    for clip in sp.clips():
        block = sp.read_clip(clip, _FIELDS)
        n = clip.num_frames if limit is None else min(clip.num_frames, limit - done)
        for i in range(n):
            index = clip.start + i
            rel = f"iuv/{split}/{index:07d}.png"
            if not cv2.imwrite(str(dest / rel), block["iuv"][i]):
                raise ShardError(f"{dest / rel}: cv2.imwrite failed")
            written.add(Path(rel).name)
            centre, scale = foreground_box(block["iuv"][i, ..., 0])
            for k, v in (("imgname", rel), ("center", centre), ("scale", scale), ("sequence_id", clip.sequence_id),
                         ("identity_id", clip.identity_id)):  # fmt: skip
                cols.setdefault(k, []).append(v)
        sl = slice(0, n)
        pose_cam = _camera_root(block["pose"][sl], block["R"][sl])
        j2 = np.concatenate([block["joints2d"][sl], block["joints_vis"][sl, :, None].astype(np.float32)], -1)
        j3 = block["joints3d_cam"][sl] - block["joints3d_cam"][sl, PELVIS : PELVIS + 1]
        extra = {
            "part": j2[:, SMPL24_INDEX], "S": np.concatenate([j3[:, SMPL24_INDEX], np.ones((n, 24, 1))], -1),
            "pose": smpl24_pose(pose_cam), "shape": block["shape"][sl, :10], "pose58": pose_cam,
            "shape50": block["shape"][sl], "weak_persp": block["weak_persp"][sl], "joints2d58": j2,
            "frame_index": block["frame_index"][sl],
        }  # fmt: skip
        for k, v in extra.items():
            cols.setdefault(k, []).append(np.asarray(v))
        done += n
        if progress is not None:
            progress(n)
        if limit is not None and done >= limit:
            break
    out = _write_npz(dest / f"{split}.npz", cols, done)
    for stale in img_dir.glob("[0-9]" * 7 + ".png"):  # an earlier export's frames the new npz does not name
        if stale.name not in written:
            stale.unlink()
    return out


def _write_npz(path: Path, cols: dict[str, list[Any]], n: int) -> Path:
    arrays: dict[str, np.ndarray] = {}
    for k in ("imgname", "sequence_id", "identity_id"):
        arrays[k] = np.array(cols.get(k, []), dtype=str)
    arrays["center"] = np.array(cols.get("center", np.zeros((0, 2))), np.float32).reshape(n, 2)
    arrays["scale"] = np.array(cols.get("scale", []), np.float32)
    for k in ("part", "S", "pose", "shape", "pose58", "shape50", "weak_persp", "joints2d58", "frame_index"):
        arrays[k] = np.concatenate(cols[k]).astype(np.int32 if k == "frame_index" else np.float32) if n else np.zeros(0)
    arrays["has_smpl"] = np.zeros(n, np.float32)
    arrays["gender"] = np.array(["n"] * n, dtype=str)
    with atomic_path(path, suffix=".npz") as tmp:
        np.savez(tmp, **arrays)  # type: ignore[arg-type]
    return path
