"""Every dataset array of a fixed smoke build is pinned by a content hash recorded from
the code before the channel registry / self-describing-shards refactor (issue 12): a
refactor that changes one value, dtype or shape of any array of any shard fails here.

The hash is over the decoded array (dtype, shape, bytes; strings as UTF-8), not the
file bytes, so new file attributes do not change it.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytestmark = pytest.mark.gl

# shard -> dataset -> first 16 hex digits of content_hash (recipes/smoke.yaml,
# sampling.max_frames=4, 1 serial worker, the cached template of atlas version 2). When an
# output is meant to change, re-record from a fresh smoke build: conftest.build_smoke(OUT),
# then build_hashes(OUT); a change of the charts alone moves only "iuv".
PINS: dict[str, dict[str, str]] = {
    "test-00000.h5": {
        "K": "bad577169335e184",
        "R": "8c2ac0a4cc323e5e",
        "barycentric": "8f351fd5f95da801",
        "clips/frame_start": "b6da5a215c93cca7",
        "clips/identity_id": "2e73e46b62397a74",
        "clips/identity_index": "6c4db46e73802e3c",
        "clips/num_frames": "ee36e7b87ca7d284",
        "clips/sequence_id": "9d9528c08b830ccc",
        "clips/sequence_index": "7ed3b749f8595ffb",
        "coco17_2d": "c5f915589ec64767",
        "coco17_3d": "451adc167b60d6ab",
        "crop_box": "e25d71e7ea9241f6",
        "depth": "f679ac7d98a04982",
        "face_id": "cca350fb5edc14e1",
        "frame_index": "d083256657191674",
        "identity_index": "cf1b91d784dc662e",
        "iuv": "2bd754a159449597",
        "joints2d": "e8620a91c7fe32d1",
        "joints3d_cam": "b46f9bfaf92cce6a",
        "joints3d_world": "ed56651ca6f66459",
        "joints_vis": "d6a8d0c8ea73558a",
        "lsp14_2d": "29db88ae3cb8bc5a",
        "lsp14_3d": "c1e6d68bd0f1a1be",
        "pose": "9807316df4cb086a",
        "root_translation": "8f97f22f26da62aa",
        "sequence_index": "b924d134669024e0",
        "shape": "ac7ed24126033020",
        "source_fps": "3b23b1bc431f8208",
        "t": "7617f9b7903a35c6",
        "weak_persp": "f1ea5958acbf5bbf",
        "weak_persp_residual": "41daee10a0af8659",
    },
    "train-00000.h5": {
        "K": "cde47500a763acc6",
        "R": "87896d0dbc9f7c94",
        "barycentric": "d4d7fda1cb376101",
        "clips/frame_start": "423d4df764f95f22",
        "clips/identity_id": "666299361995bbef",
        "clips/identity_index": "ccd88c9685510ba4",
        "clips/num_frames": "ff14fd42622adaf3",
        "clips/sequence_id": "17728fbbe2d59737",
        "clips/sequence_index": "57eced15c7c393b3",
        "coco17_2d": "9cca1f7a3a911c35",
        "coco17_3d": "20fd979ba61c8ad1",
        "crop_box": "a145dbb2d6ba1ec7",
        "depth": "efd47de5879b637a",
        "face_id": "ac8487c01a55d87e",
        "frame_index": "40c07253d3937d2e",
        "identity_index": "87bdda3c80fd2aeb",
        "iuv": "57701320e978321f",
        "joints2d": "58084cd24a132243",
        "joints3d_cam": "c79c516098f3d50a",
        "joints3d_world": "28eac70e947fa922",
        "joints_vis": "842468070b1d054c",
        "lsp14_2d": "b7b1ea6fe9e16bc1",
        "lsp14_3d": "91ec31c7dfac39cf",
        "pose": "28e23ec45882eeb2",
        "root_translation": "6b41677df08bdd70",
        "sequence_index": "761eaff3f1836d8c",
        "shape": "35d205ab6d8ae052",
        "source_fps": "f8d95909c8a89f40",
        "t": "87a69eb82ac42749",
        "weak_persp": "e3b5fe89b9aa0644",
        "weak_persp_residual": "5f379ef43ece2fb7",
    },
}


def content_hash(ds: Any) -> str:
    """sha256 of an h5py dataset's decoded content: dtype, shape, then the bytes."""
    data = ds[()]
    h = hashlib.sha256()
    if ds.dtype.kind == "O":  # variable-length strings
        items = [v.decode() if isinstance(v, bytes) else str(v) for v in np.asarray(data).reshape(-1)]
        h.update(f"str{tuple(ds.shape)}".encode())
        h.update("\0".join(items).encode())
    else:
        a = np.ascontiguousarray(data)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()[:16]


def shard_hashes(path: Path) -> dict[str, str]:
    """dataset path -> content_hash for every dataset in the shard (groups walked)."""
    import h5py
    import hdf5plugin  # noqa: F401 - Zstd shards

    out: dict[str, str] = {}
    with h5py.File(path, "r", locking=False) as f:
        f.visititems(lambda name, obj: out.__setitem__(name, content_hash(obj)) if isinstance(obj, h5py.Dataset) else None)
    return dict(sorted(out.items()))


def build_hashes(out: Path) -> dict[str, dict[str, str]]:
    """shard name -> shard_hashes of a built dataset directory."""
    return {p.name: shard_hashes(p) for p in sorted((out / "shards").glob("*.h5"))}


@pytest.fixture(scope="module")
def built(smoke_build: Path) -> dict[str, dict[str, str]]:
    return build_hashes(smoke_build)


def test_every_dataset_array_matches_its_pin(built: dict[str, dict[str, str]]) -> None:
    assert sorted(built) == sorted(PINS)
    for shard, want in PINS.items():
        got = built[shard]
        assert sorted(got) == sorted(want), shard  # no dataset added or lost
        changed = {k: (want[k], got[k]) for k in want if got[k] != want[k]}
        assert not changed, f"{shard}: arrays changed: {changed}"
    assert [len(v) for v in PINS.values()] == [31, 31]  # 25 per-frame fields + 6 clip fields, each shard


def test_content_hash_sees_one_changed_value(tmp_path: Path) -> None:
    import h5py

    path = tmp_path / "x.h5"
    with h5py.File(path, "w") as f:
        f["a"] = np.arange(6, dtype=np.int32).reshape(2, 3)
    before = shard_hashes(path)
    with h5py.File(path, "a") as f:
        f["a"][1, 2] = 7
    assert shard_hashes(path)["a"] != before["a"]
    with h5py.File(path, "w") as f:  # same bytes, other shape: another hash
        f["a"] = np.arange(6, dtype=np.int32).reshape(3, 2)
    assert shard_hashes(path)["a"] != before["a"]
