"""Stand-ins for build tests: a tiny template (a box around every joint), pre-retargeted
``.npz`` motions, and a recipe writer. They make pipeline tests independent of the
real template, the retargeter and GL (``render.engine: stub``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import scipy.sparse as sp
import yaml

from mocagen.body import skeleton
from mocagen.body.template import Template

_OFFSETS = {
    "pelvis": (0, 0.95, 0), "hip": (0.1, -0.05, 0), "knee": (0, -0.42, 0), "ankle": (0, -0.42, 0),
    "foot": (0, -0.05, 0.12), "spine": (0, 0.1, 0), "neck": (0, 0.07, 0), "collar": (0.07, 0.05, 0),
    "shoulder": (0.1, 0, 0), "elbow": (0.27, 0, 0), "wrist": (0.24, 0, 0), "hand": (0.07, 0, 0),
    "head_top": (0, 0.16, 0), "head": (0, 0.08, 0),
}  # fmt: skip
_CUBE = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], np.float32) * 0.04
_QUADS = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]


def _offset(name: str) -> np.ndarray:
    if name == "root":
        return np.zeros(3)
    base = name.split("_", 1)[1] if name.startswith(("left_", "right_")) else name
    key = next((k for k in _OFFSETS if base.startswith(k)), None)
    off = np.array(_OFFSETS[key] if key else (0.03, 0, 0), np.float64)
    if name.startswith("right_"):
        off[0] = -off[0]
    return off


def tiny_template() -> Template:
    J = skeleton.NUM_JOINTS
    rest = np.zeros((J, 3))
    for j, name in enumerate(skeleton.JOINT_NAMES):
        p = skeleton.PARENTS[j]
        rest[j] = (rest[p] if p >= 0 else 0) + _offset(name)
    verts = (rest[:, None, :] + _CUBE[None]).reshape(-1, 3).astype(np.float32)
    faces = np.array([[8 * j + q[0], 8 * j + q[i], 8 * j + q[i + 1]] for j in range(J) for q in _QUADS for i in (1, 2)], np.int32)
    V = len(verts)
    reg = sp.csr_matrix((np.full(V, 1 / 8), (np.repeat(np.arange(J), 8), np.arange(V))), shape=(J, V))
    lsp = [9, 6, 3, 2, 5, 8, 27, 25, 23, 22, 24, 26, 15, 21]
    coco = [20, 20, 20, 20, 20, 22, 23, 24, 25, 26, 27, 2, 3, 5, 6, 8, 9]
    rng = np.random.default_rng(0)
    face_joint = np.repeat(np.arange(J), 12)
    return Template(
        vertices=verts, faces=faces, joint_names=skeleton.JOINT_NAMES, parents=skeleton.PARENTS,
        skin_indices=np.repeat(np.arange(J), 8)[:, None].astype(np.int32), skin_weights=np.ones((V, 1), np.float32),
        joint_regressor=reg, shape_dirs=(rng.normal(size=(50, V, 3)) * 0.002).astype(np.float32),
        shape_std=np.full(50, 0.01, np.float32), face_parts=(1 + face_joint % 24).astype(np.uint8),
        corner_uv=rng.uniform(0, 1, (len(faces), 3, 2)).astype(np.float32),
        lsp14_regressor=sp.csr_matrix(reg[lsp]), coco17_regressor=sp.csr_matrix(reg[coco]),
        joint_flip=skeleton.FLIP_PERMUTATION, part_flip=np.arange(25), vertex_flip=np.arange(V),
        smpl24_index=skeleton.SMPL24_INDEX, meta={"stand_in": True},
    )  # fmt: skip


def write_motion(path: Path, frames: int, seed: int, fps: float = 30.0) -> Path:
    """A smooth random pre-retargeted motion (.npz)."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, frames)[:, None, None]
    theta = (0.3 * np.sin(2 * np.pi * (t * rng.uniform(0.5, 2, (1, 58, 3)) + rng.uniform(0, 1, (1, 58, 3))))).astype(np.float32)
    theta[:, 0] = 0
    trans = np.zeros((frames, 3), np.float32)
    trans[:, 2] = np.linspace(0, 0.5, frames)
    np.savez(path, theta=theta, root_translation=trans, fps=np.float64(fps), source_fps=np.float64(fps))
    return path


def smoke_recipe(tmp_path: Path, motion_dir: Path, template: Path, **over: object) -> Path:
    """Write a small stub-engine recipe; ``over`` maps dotted keys to values."""
    raw: dict = {
        "name": "test", "seed": 7,
        "sources": {"motions": str(motion_dir / "*.npz"), "identities": {"random": 6, "seed": 3}, "template": str(template)},
        "sampling": {"shapes_per_sequence": 2, "frame_stride": 2},
        "split": {"train_fraction": 0.6},
        "render": {"resolution": [48, 48], "engine": "stub", "channels": ["iuv", "depth", "face_id"]},
        "output": {"dir": str(tmp_path / "out"), "shard_size_mb": 0.04, "compression": {"chunk_frames": 4, "gt_chunk_frames": 16}},
        "parallel": {"workers": 1, "backend": "serial"},
    }
    for key, val in over.items():
        node = raw
        *head, last = key.split(".")
        for part in head:
            node = node.setdefault(part, {})
        node[last] = val
    path = tmp_path / "recipe.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path
