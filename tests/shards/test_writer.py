"""ShardWriter: round trip, schema conformance, determinism, atomicity."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import hdf5plugin  # noqa: F401 - registers Zstd for reading
import numpy as np
import pytest

from mocagen.errors import ShardError
from mocagen.shards.schema import SCHEMA_VERSION, Compression, fields_for_channels
from mocagen.shards.writer import ShardWriter, sha256_file

H, W = 32, 24


def fake_clip(n: int, seed: int, channels=("iuv",)) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    out = {}
    for spec in fields_for_channels(channels):
        shape = (n, *spec.resolved_shape(H, W))
        if spec.dtype.startswith("float"):
            out[spec.name] = rng.normal(size=shape).astype(spec.dtype)
        else:
            out[spec.name] = rng.integers(0, 25, size=shape).astype(spec.dtype)
    return out


SMALL = Compression(chunk_frames=4, gt_chunk_frames=8)


def _write(path: Path, clips, compression=SMALL, channels=("iuv",)):
    w = ShardWriter(path, H, W, channels, compression, attrs={"split": "train", "template_hash": "t", "recipe_hash": "r"})
    for i, c in enumerate(clips):
        w.add_clip(c, sequence_index=i, identity_index=10 + i, sequence_id=f"seq/{i}", identity_id=f"id{i}")
    return w.close()


@pytest.mark.parametrize("codec", ["zstd", "gzip", "lzf", "none"])
def test_round_trip(tmp_path: Path, codec: str) -> None:
    channels = ("iuv", "depth", "face_id")
    clips = [fake_clip(n, s, channels) for s, n in enumerate([5, 13, 1])]
    info = _write(tmp_path / "train-00000.h5", clips, Compression(codec=codec, level=1, chunk_frames=4, gt_chunk_frames=8), channels)
    assert info.num_frames == 19 and info.num_clips == 3
    assert info.sequences == [0, 1, 2] and info.identities == [10, 11, 12]
    assert info.sha256 == sha256_file(tmp_path / "train-00000.h5")
    assert not (tmp_path / "train-00000.h5.incomplete").exists()
    with h5py.File(tmp_path / "train-00000.h5", "r") as f:
        assert f.attrs["schema_version"] == SCHEMA_VERSION
        assert f.attrs["split"] == "train" and f.attrs["num_frames"] == 19
        assert json.loads(f.attrs["channels"]) == list(channels)
        for spec in fields_for_channels(channels):
            ds = f[spec.name]
            assert ds.dtype == np.dtype(spec.dtype), spec.name
            assert ds.shape == (19, *spec.resolved_shape(H, W))
            np.testing.assert_array_equal(ds[5:18], clips[1][spec.name])
            np.testing.assert_array_equal(ds[18], clips[2][spec.name][0])
        np.testing.assert_array_equal(f["clips/frame_start"][:], [0, 5, 18])
        np.testing.assert_array_equal(f["clips/num_frames"][:], [5, 13, 1])
        assert [s.decode() for s in f["clips/sequence_id"][:]] == ["seq/0", "seq/1", "seq/2"]


def test_bytes_are_deterministic(tmp_path: Path) -> None:
    clips = [fake_clip(n, s) for s, n in enumerate([7, 9])]
    a = _write(tmp_path / "a" / "train-00000.h5", clips)
    b = _write(tmp_path / "b" / "train-00000.h5", clips)
    assert a.sha256 == b.sha256


def test_abort_leaves_nothing(tmp_path: Path) -> None:
    path = tmp_path / "test-00000.h5"
    with pytest.raises(RuntimeError):
        with ShardWriter(path, H, W) as w:
            w.add_clip(fake_clip(3, 0), 0, 0, "s", "i")
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_wrong_shape_is_refused(tmp_path: Path) -> None:
    clip = fake_clip(3, 0)
    clip["pose"] = clip["pose"][:, :57]
    w = ShardWriter(tmp_path / "x.h5", H, W)
    with pytest.raises(ShardError, match=r"pose: expected shape \(3, 58, 3\), found \(3, 57, 3\)"):
        w.add_clip(clip, 0, 0, "s", "i")
    w.abort()
    assert list(tmp_path.iterdir()) == []
