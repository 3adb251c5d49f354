"""Every dataset array of a fixed smoke build is pinned by a content hash: a change of one
value, dtype or shape of any array of any shard fails here, on any machine, and under
each setting of the knobs that take other code paths on other CPUs (OpenBLAS kernels,
llvmpipe's vector width, thread counts, EGL or OSMesa).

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
# sampling.max_frames=4, 1 serial worker, the shipped template).
PINS: dict[str, dict[str, str]] = {
    "test-00000.h5": {
        "K": "7767a228eff5026b",
        "R": "8c2ac0a4cc323e5e",
        "barycentric": "fde83405d08b8b29",
        "clips/frame_start": "b6da5a215c93cca7",
        "clips/identity_id": "2e73e46b62397a74",
        "clips/identity_index": "6c4db46e73802e3c",
        "clips/num_frames": "ee36e7b87ca7d284",
        "clips/sequence_id": "9d9528c08b830ccc",
        "clips/sequence_index": "7ed3b749f8595ffb",
        "coco17_2d": "a0333c9d8c27c677",
        "coco17_3d": "f8bf851adf532755",
        "crop_box": "32c97a045661dc38",
        "depth": "ab5b97a99cc806f3",
        "face_id": "411398193d68e764",
        "frame_index": "d083256657191674",
        "identity_index": "cf1b91d784dc662e",
        "iuv": "cb95e90c21ee51cd",
        "joints2d": "067f9ce7a3785381",
        "joints3d_cam": "ae676436f8ec92ac",
        "joints3d_world": "73a8ca37de686611",
        "joints_vis": "896b42c1d097c1dd",
        "lsp14_2d": "f0bb9227746bd8f0",
        "lsp14_3d": "b6c066ab30a41015",
        "pose": "68b03cd5e624307a",
        "root_translation": "0e11ef80e7424a41",
        "sequence_index": "b924d134669024e0",
        "shape": "ac7ed24126033020",
        "source_fps": "3b23b1bc431f8208",
        "t": "1a42a14d48d60510",
        "weak_persp": "4b3e6acddf4bf135",
        "weak_persp_residual": "f5c3f0cb40ba7184",
    },
    "train-00000.h5": {
        "K": "69f864e46ac614b1",
        "R": "87896d0dbc9f7c94",
        "barycentric": "11885b2c1ae91ce1",
        "clips/frame_start": "423d4df764f95f22",
        "clips/identity_id": "666299361995bbef",
        "clips/identity_index": "ccd88c9685510ba4",
        "clips/num_frames": "ff14fd42622adaf3",
        "clips/sequence_id": "17728fbbe2d59737",
        "clips/sequence_index": "57eced15c7c393b3",
        "coco17_2d": "7514070eea32b401",
        "coco17_3d": "bda296bd49e8e034",
        "crop_box": "63824a4fe7b1cb13",
        "depth": "57af66d483f25f3b",
        "face_id": "fe37eabd34b4f1f1",
        "frame_index": "40c07253d3937d2e",
        "identity_index": "87bdda3c80fd2aeb",
        "iuv": "2eee09455a2e4f1f",
        "joints2d": "d08f3e290af03227",
        "joints3d_cam": "0c07ee0afecbffcb",
        "joints3d_world": "c86d36c4b948c13f",
        "joints_vis": "6eacb1d7446be790",
        "lsp14_2d": "d6c5c9ff9b2c5745",
        "lsp14_3d": "9b7cf5c59ca54c82",
        "pose": "ada1b94b8b9fd9ad",
        "root_translation": "58b7d64b074f3a5a",
        "sequence_index": "761eaff3f1836d8c",
        "shape": "35d205ab6d8ae052",
        "source_fps": "f8d95909c8a89f40",
        "t": "70ab996bffd0bfee",
        "weak_persp": "8adadf0b4dc8ed23",
        "weak_persp_residual": "a358dec872be6c4d",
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


# Settings that take other code paths, as another CPU or machine would. The shipped template
# and population take the derivation (torch/warp kernels) out of the build.
KNOBS: dict[str, dict[str, str]] = {
    "openblas-skylakex-1-thread": {"OPENBLAS_CORETYPE": "SkylakeX", "OMP_NUM_THREADS": "1"},
    "openblas-zen": {"OPENBLAS_CORETYPE": "Zen"},
    "llvmpipe-128-bit": {"LP_NATIVE_VECTOR_WIDTH": "128"},
    "osmesa-128-bit": {"MOCAGEN_GL": "osmesa", "LP_NATIVE_VECTOR_WIDTH": "128", "OMP_NUM_THREADS": "2"},
    "numpy-without-avx512-avx2": {"NPY_DISABLE_CPU_FEATURES": "AVX512F AVX512CD AVX512_SKX AVX512_CLX AVX512_CNL AVX512_ICL AVX512_SPR AVX2 FMA3"},
}


@pytest.mark.slow
@pytest.mark.parametrize("knob", sorted(KNOBS))
def test_pins_hold_under_every_knob(knob: str, smoke_build: Path, smoke_builder: Any, tmp_path: Path) -> None:  # noqa: ARG001
    out = tmp_path / "smoke"
    smoke_builder(out, KNOBS[knob])
    got = build_hashes(out)
    changed = {f"{s}:{k}" for s, want in PINS.items() for k in want if got.get(s, {}).get(k) != want[k]}
    assert not changed, f"{knob}: arrays changed: {sorted(changed)}"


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
