"""A stand-in body template for retarget tests: the real cached template when it
exists, else a minimal valid template whose rest joints are anny's default body
(data/anny_rest_joints.npy, the same joint derivation as the real template)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import scipy.sparse as sp

REST_JOINTS = Path(__file__).parent / "data" / "anny_rest_joints.npy"


def make_stand_in():  # type: ignore[no-untyped-def]
    """A Template with 58 vertices at the rest joints (identity joint regressor)."""
    from mocagen.body.skeleton import FLIP_PERMUTATION, JOINT_NAMES, PARENTS, SMPL24_INDEX
    from mocagen.body.template import Template

    J = np.load(REST_JOINTS).astype(np.float32)
    V = len(J)
    return Template(
        vertices=J, faces=np.array([[0, 2, 3]], np.int32), joint_names=JOINT_NAMES, parents=PARENTS,
        skin_indices=np.arange(V, dtype=np.int32)[:, None], skin_weights=np.ones((V, 1), np.float32),
        joint_regressor=sp.identity(V, format="csr", dtype=np.float32),
        shape_dirs=np.zeros((1, V, 3), np.float32), shape_std=np.ones(1, np.float32),
        face_parts=np.ones(1, np.uint8), corner_uv=np.zeros((1, 3, 2), np.float32),
        lsp14_regressor=sp.csr_matrix((14, V), dtype=np.float32), coco17_regressor=sp.csr_matrix((17, V), dtype=np.float32),
        joint_flip=FLIP_PERMUTATION, part_flip=np.arange(25), vertex_flip=FLIP_PERMUTATION,
        smpl24_index=SMPL24_INDEX, meta={"stand_in": True},
    )  # fmt: skip


def template_file(tmp_dir: Path) -> Path:
    """Path of a template .npz: the cached real one, else the stand-in written to tmp_dir."""
    from mocagen.body.template import default_template_path, save_template

    real = default_template_path()
    if real.exists():
        return real
    path = tmp_dir / "stand_in_template.npz"
    if not path.exists():
        save_template(make_stand_in(), path)
    return path
