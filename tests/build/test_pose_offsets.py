"""sampling.pose_offsets in a build: train bodies get their joint offsets, the test split and
the recipe hash of a recipe without them stay as they were."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
from stand_ins import smoke_recipe

from mocagen.body.skeleton import JOINT_NAMES
from mocagen.pipeline.stages import build
from mocagen.recipe.load import load_recipe, recipe_hash
from mocagen.sampling.offsets import OFFSET_JOINTS


def _read(out: Path) -> dict[str, dict[str, np.ndarray]]:
    got: dict[str, dict[str, list[np.ndarray]]] = {"train": {}, "test": {}}
    for path in sorted((out / "shards").glob("*.h5")):
        with h5py.File(path, "r") as f:
            for k in ("pose", "joints3d_world", "iuv"):
                got[str(f.attrs["split"])].setdefault(k, []).append(f[k][:])
    return {s: {k: np.concatenate(v) for k, v in d.items()} for s, d in got.items()}


def test_offsets_reach_train_bodies_only(tmp_path: Path, motion_dir: Path, tiny_template_path: Path) -> None:
    for d in "abc":
        (tmp_path / d).mkdir()
    plain = load_recipe(smoke_recipe(tmp_path / "a", motion_dir, tiny_template_path))
    off = load_recipe(smoke_recipe(tmp_path / "b", motion_dir, tiny_template_path, **{"sampling.pose_offsets": 1.0}))
    zero = load_recipe(smoke_recipe(tmp_path / "c", motion_dir, tiny_template_path, **{"sampling.pose_offsets": 0.0}))
    assert recipe_hash(zero) == recipe_hash(plain) != recipe_hash(off)
    build(plain, progress=False), build(off, progress=False)
    a, b = _read(tmp_path / "a" / "out"), _read(tmp_path / "b" / "out")
    for k in ("pose", "joints3d_world", "iuv"):
        np.testing.assert_array_equal(a["test"][k], b["test"][k])
    offset = [JOINT_NAMES.index(n) for n in OFFSET_JOINTS]
    others = [j for j in range(len(JOINT_NAMES)) if j not in offset]
    pa, pb = a["train"]["pose"], b["train"]["pose"]
    assert pa.shape == pb.shape and len(pa) == 42
    np.testing.assert_array_equal(pa[:, others], pb[:, others])
    turned = np.degrees(np.linalg.norm(pa[:, offset] - pb[:, offset], axis=-1))  # rad -> deg, about the offset
    assert (turned.max(axis=0) > 3.0).all(), turned.max(axis=0)
    # the stored joints follow the stored pose: the hands move, the legs do not
    ja, jb = a["train"]["joints3d_world"], b["train"]["joints3d_world"]
    legs = [JOINT_NAMES.index(n) for n in ("left_hip", "left_knee", "left_ankle", "right_foot")]
    np.testing.assert_allclose(ja[:, legs], jb[:, legs], atol=1e-5)
    hands = [JOINT_NAMES.index(n) for n in ("left_hand", "right_hand", "head_top")]
    assert np.linalg.norm(ja[:, hands] - jb[:, hands], axis=-1).max() > 0.01
