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
        "K": "6aa756efbb70179f",
        "R": "f783c896b5284a2a",
        "barycentric": "12253d3d06b935ba",
        "clips/frame_start": "b6da5a215c93cca7",
        "clips/identity_id": "2e73e46b62397a74",
        "clips/identity_index": "6c4db46e73802e3c",
        "clips/num_frames": "ee36e7b87ca7d284",
        "clips/sequence_id": "6b07775f80168c7b",
        "clips/sequence_index": "7ed3b749f8595ffb",
        "coco17_2d": "c1862c2765f50d43",
        "coco17_3d": "22ae1fd2a29f40bb",
        "crop_box": "9c870ff2a674c0ad",
        "depth": "43a98abdc6fe418f",
        "face_id": "499d6d35a8349ae0",
        "frame_index": "d083256657191674",
        "identity_index": "cf1b91d784dc662e",
        "iuv": "24752dd9a4a1d7af",
        "joints2d": "f7d0bc98b893ae85",
        "joints3d_cam": "d4c15302daf9e912",
        "joints3d_world": "16d7a6d3c385a099",
        "joints_vis": "84c1c17c1941532e",
        "lsp14_2d": "01c64fc704fc7d8d",
        "lsp14_3d": "adafb3fd434aa165",
        "pose": "653bf80c6ea07aff",
        "root_translation": "8f97f22f26da62aa",
        "sequence_index": "b924d134669024e0",
        "shape": "ac7ed24126033020",
        "source_fps": "3b23b1bc431f8208",
        "t": "fc651d9bcc6c6a93",
        "weak_persp": "aeff531ce97f8872",
        "weak_persp_residual": "a7d4f1a9316e6a13",
    },
    "train-00000.h5": {
        "K": "46637258b5261f78",
        "R": "b783c8d0d8ab7ea5",
        "barycentric": "b499244bf92f9fdd",
        "clips/frame_start": "423d4df764f95f22",
        "clips/identity_id": "666299361995bbef",
        "clips/identity_index": "ccd88c9685510ba4",
        "clips/num_frames": "ff14fd42622adaf3",
        "clips/sequence_id": "297570554e8b12ad",
        "clips/sequence_index": "57eced15c7c393b3",
        "coco17_2d": "91416ed10c8e1ba5",
        "coco17_3d": "57cd6068a07fcf33",
        "crop_box": "e44f2101bd876095",
        "depth": "0806ae531abeede7",
        "face_id": "5758faa93cb475da",
        "frame_index": "40c07253d3937d2e",
        "identity_index": "87bdda3c80fd2aeb",
        "iuv": "a3dea979eda86649",
        "joints2d": "777b5ba40ffc64d9",
        "joints3d_cam": "a5cb6063e2e91f1d",
        "joints3d_world": "c1cf2a59c7df8354",
        "joints_vis": "dfe73e8cd3a380a2",
        "lsp14_2d": "09b3208319171348",
        "lsp14_3d": "74253dd05ba8f056",
        "pose": "da4513fa464b445f",
        "root_translation": "e619cfb6723e2727",
        "sequence_index": "761eaff3f1836d8c",
        "shape": "35d205ab6d8ae052",
        "source_fps": "f8d95909c8a89f40",
        "t": "58d7a849a4d0ece3",
        "weak_persp": "581149f23f0f6e03",
        "weak_persp_residual": "5088be7bc3b71566",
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


if __name__ == "__main__":  # re-record: python tests/shards/test_content_pins.py OUT_DIR, then paste PINS
    import json
    import sys

    sys.path.insert(0, str(Path(__file__).parent))
    from conftest import build_smoke  # type: ignore[import-not-found]

    target = Path(sys.argv[1])
    build_smoke(target)
    print("PINS: dict[str, dict[str, str]] = " + json.dumps(build_hashes(target), indent=4) + "")
