"""Retargeted clip files and the clip cache."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from mocagen.errors import InputFileError
from mocagen.motion.synth import write_synth_clips
from mocagen.retarget.cache import cache_path, load_clip, retarget_file, save_clip


@pytest.fixture(scope="module")
def walk(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("synth")
    return next(p for p in write_synth_clips(out) if p.stem == "walk")


def test_round_trip(tmp_path: Path, body, walk: Path) -> None:  # type: ignore[no-untyped-def]
    clip = retarget_file(walk, body, use_cache=False)
    path = save_clip(clip, tmp_path / "w.npz")
    back = load_clip(path)
    assert np.array_equal(back.theta, clip.theta) and np.array_equal(back.root_translation, clip.root_translation)
    assert np.array_equal(back.coverage, clip.coverage) and back.joint_map == "mixamo"
    assert back.source_sha256 == clip.source_sha256 and back.source_fps == 30.0
    assert back.meta["template_hash"] == body.content_hash
    assert not list(tmp_path.glob("*.incomplete"))


def test_cache_hit_and_keys(body, walk: Path) -> None:  # type: ignore[no-untyped-def]
    target = cache_path(walk, body)
    assert not target.exists()
    first = retarget_file(walk, body)
    assert target.exists() and target.parent.name == "clips"
    stamp = target.stat().st_mtime_ns
    second = retarget_file(walk, body)
    assert target.stat().st_mtime_ns == stamp  # read back, not rewritten
    assert np.array_equal(first.theta, second.theta)
    assert cache_path(walk, body, "mixamo") != target != cache_path(walk, body, unit_scale=0.01)


def test_damaged_cache_entry_is_rebuilt(body, walk: Path) -> None:  # type: ignore[no-untyped-def]
    target = cache_path(walk, body)
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_bytes(b"not a zip")
    clip = retarget_file(walk, body)
    assert clip.num_frames == 121 and load_clip(target).num_frames == 121


def test_load_clip_errors(tmp_path: Path) -> None:
    bad = tmp_path / "bad.npz"
    np.savez(bad, theta=np.zeros((3, 57, 3), np.float32))
    with pytest.raises(InputFileError, match="bad.npz"):
        load_clip(bad)
    os.remove(bad)
    bad.write_bytes(b"\x89PNG\r\n")
    with pytest.raises(InputFileError, match="bad.npz"):
        load_clip(bad)
