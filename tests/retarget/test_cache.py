"""Retargeted clip files and the one clip cache (mocagen.retarget.cache)."""

from __future__ import annotations

import importlib
import os
from pathlib import Path

import numpy as np
import pytest

import mocagen.retarget.cache as cache
from mocagen.errors import InputFileError
from mocagen.motion.synth import write_synth_clips
from mocagen.retarget.cache import (
    PRE_RETARGETED,
    cache_path,
    clip_key,
    file_sha256,
    load_clip,
    read_or_retarget,
    retarget_file,
    save_clip,
    used_map,
)
from mocagen.retarget.maps import BUILTIN_MAPS

transfer_module = importlib.import_module("mocagen.retarget.transfer")


@pytest.fixture(scope="module")
def walk(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("synth")
    return next(p for p in write_synth_clips(out) if p.stem == "walk")


@pytest.fixture()
def calls(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Source paths retargeted (not read from the cache) during the test."""
    seen: list[str] = []
    real = cache.retarget_clip

    def counting(source, template, joint_map=None):  # type: ignore[no-untyped-def]
        seen.append(str(source.path))
        return real(source, template, joint_map)

    monkeypatch.setattr(cache, "retarget_clip", counting)
    return seen


def test_round_trip(tmp_path: Path, body, walk: Path) -> None:  # type: ignore[no-untyped-def]
    clip = retarget_file(walk, body, use_cache=False)
    path = save_clip(clip, tmp_path / "w.npz")
    back = load_clip(path)
    assert np.array_equal(back.theta, clip.theta) and np.array_equal(back.root_translation, clip.root_translation)
    assert np.array_equal(back.coverage, clip.coverage) and back.joint_map == "mixamo"
    assert back.source_sha256 == clip.source_sha256 == file_sha256(walk) and back.source_fps == 30.0
    assert back.meta["template_hash"] == body.content_hash and back.meta["transfer_version"] == transfer_module.TRANSFER_VERSION
    assert used_map(back) == f"mixamo:{BUILTIN_MAPS['mixamo'].digest}"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["w.npz"]  # no temp file left


def test_pre_retargeted_npz_is_read_by_the_same_reader(tmp_path: Path) -> None:
    theta = np.full((4, 58, 3), 0.25, np.float32)
    np.savez(tmp_path / "m.npz", theta=theta, root_translation=np.zeros((4, 3), np.float32), fps=np.float64(30))
    clip = load_clip(tmp_path / "m.npz")
    assert clip.num_frames == 4 and clip.source_fps == 30.0 and clip.coverage.sum() == 58
    assert used_map(clip) == PRE_RETARGETED and clip.source_path == str(tmp_path / "m.npz")


def test_cache_hit_and_keys(body, walk: Path, calls: list[str]) -> None:  # type: ignore[no-untyped-def]
    sha = file_sha256(walk)
    key = clip_key(sha, body.content_hash)
    target = cache_path(key)
    assert not target.exists()
    first = retarget_file(walk, body)
    assert target.exists() and target.parent.name == "clips" and target.name.startswith(sha[:20])
    stamp = target.stat().st_mtime_ns
    second = retarget_file(walk, body)
    assert target.stat().st_mtime_ns == stamp and len(calls) == 1  # read back, not rewritten
    assert np.array_equal(first.theta, second.theta)
    # every input of the clip is in its key
    others = [clip_key(sha, body.content_hash, "mixamo"), clip_key(sha, body.content_hash, unit_scale=0.01),
              clip_key(sha, "0" * 64), clip_key("f" * 64, body.content_hash)]
    assert len({key.digest, *(k.digest for k in others)}) == 5
    assert key.transfer_version == transfer_module.TRANSFER_VERSION and key.joint_map.startswith("auto:")


def test_yaml_map_key_is_its_name_and_content(tmp_path: Path, body) -> None:  # type: ignore[no-untyped-def]
    table = "".join(f"  {k}: {v}\n" for k, v in BUILTIN_MAPS["mixamo"].joints.items())
    a, b, c = tmp_path / "a.yaml", tmp_path / "b.yaml", tmp_path / "c.yaml"
    a.write_text("name: rig\njoints:\n" + table)
    b.write_text("# same table, other bytes\nname: rig\ndescription: x\njoints:\n" + table)
    c.write_text("name: rig\njoints:\n" + table.replace("LeftHand\n", "LeftHandX\n", 1))
    ka, kb, kc = (clip_key("a" * 64, body.content_hash, p) for p in (a, b, c))
    assert ka == kb and ka.joint_map.startswith("rig:") and kc.digest != ka.digest


def test_transfer_version_bump_re_retargets(monkeypatch: pytest.MonkeyPatch, body, walk: Path,  # type: ignore[no-untyped-def]
                                            calls: list[str]) -> None:  # fmt: skip
    old = cache_path(clip_key(file_sha256(walk), body.content_hash))
    retarget_file(walk, body)
    bumped = transfer_module.TRANSFER_VERSION + "-next"
    monkeypatch.setattr(transfer_module, "TRANSFER_VERSION", bumped)
    new = cache_path(clip_key(file_sha256(walk), body.content_hash))
    clip = retarget_file(walk, body)
    assert new != old and old.exists() and new.exists() and calls == [str(walk), str(walk)]
    assert clip.meta["transfer_version"] == bumped and load_clip(new).meta["transfer_version"] == bumped


def _truncated(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def _flipped(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[200] ^= 0xFF  # inside theta: the member's CRC no longer matches
    path.write_bytes(bytes(data))


def _nan_theta(path: Path) -> None:
    clip = load_clip(path)
    clip.theta[0, 0, 0] = np.nan
    save_clip(clip, path)


@pytest.mark.parametrize("damage", [
    lambda p: p.write_bytes(b"not a zip"), lambda p: p.write_bytes(b""), _truncated, _flipped, _nan_theta,
    lambda p: np.savez(p, theta=np.zeros((3, 58, 3), np.float32)),
], ids=["garbage", "empty", "truncated", "bad-crc", "nan", "missing-keys"])  # fmt: skip
def test_damaged_cache_entry_is_a_miss(body, walk: Path, damage, calls: list[str]) -> None:  # type: ignore[no-untyped-def]
    key = clip_key(file_sha256(walk), body.content_hash)
    target = cache_path(key)
    good = retarget_file(walk, body)
    damage(target)
    clip = read_or_retarget(walk, body, key, target)
    assert clip.num_frames == 121 and np.array_equal(clip.theta, good.theta) and len(calls) == 2
    assert np.array_equal(load_clip(target).theta, good.theta)  # rewritten whole


def test_load_clip_errors(tmp_path: Path) -> None:
    bad = tmp_path / "bad.npz"
    np.savez(bad, theta=np.zeros((3, 57, 3), np.float32), root_translation=np.zeros((3, 3), np.float32), fps=30.0)
    with pytest.raises(InputFileError, match=r"bad.npz:theta: expected shape \(T, 58, 3\)"):
        load_clip(bad)
    os.remove(bad)
    bad.write_bytes(b"\x89PNG\r\n")
    with pytest.raises(InputFileError, match="bad.npz"):
        load_clip(bad)


def test_reader_version_bump_re_retargets(monkeypatch: pytest.MonkeyPatch, body, walk: Path,  # type: ignore[no-untyped-def]
                                          calls: list[str]) -> None:  # fmt: skip
    """A reader change (READER_VERSION) is a different clip: a new cache file, read again."""
    from mocagen.motion import registry

    old = cache_path(clip_key(file_sha256(walk), body.content_hash))
    retarget_file(walk, body)
    retarget_file(walk, body)  # a hit
    monkeypatch.setattr(registry, "READER_VERSION", registry.READER_VERSION + 1)
    key = clip_key(file_sha256(walk), body.content_hash)
    assert key.reader_version == str(registry.READER_VERSION) and cache_path(key) != old
    retarget_file(walk, body)
    assert cache_path(key).exists() and calls == [str(walk), str(walk)]
