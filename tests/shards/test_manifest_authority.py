"""The manifest is the authority: a shard attribute edited with h5py, or a manifest edited by
hand, is refused when the dataset is opened, by every reader, naming file, attribute and
both values; hostile files in place of shards or of the manifest are one line each."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest

from mocagen.errors import ShardError
from mocagen.shards import open_dataset

pytestmark = pytest.mark.gl

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def copy(smoke_build: Path, tmp_path: Path) -> Path:
    out = tmp_path / "ds"
    shutil.copytree(smoke_build, out)
    return out


def cli(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), *sys.path])}
    return subprocess.run([sys.executable, "-m", "mocagen", *args], capture_output=True, text=True, env=env, timeout=300)


def one_line(proc: subprocess.CompletedProcess) -> str:
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 1 and len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    return lines[0]


# attribute -> (value written into train-00000.h5, value the manifest holds)
EDITS: dict[str, tuple[Any, Any]] = {
    "num_frames": (55, 56),
    "num_clips": (13, 14),
    "split": ("test", "train"),
    "height": (112, 224),
    "width": (225, 224),
    "channels": ('["iuv"]', ["iuv", "depth", "face_id"]),
}


@pytest.mark.parametrize("key", sorted(EDITS))
def test_edited_attribute_is_refused_by_every_reader(copy: Path, key: str) -> None:
    path = copy / "shards" / "train-00000.h5"
    new, manifest_value = EDITS[key]
    with h5py.File(path, "r+") as f:
        f.attrs[key] = new
    with pytest.raises(ShardError) as err:
        open_dataset(copy)
    msg = str(err.value)
    found = json.loads(new) if key == "channels" else new
    assert msg.startswith(f"{path}: attribute {key!r}: expected {manifest_value!r} (manifest.json), found {found!r}")
    assert "mocagen build" in msg and "\n" not in msg
    assert one_line(cli("inspect", str(copy))) == f"error: {msg}"
    proc = cli("validate", str(copy), "--sample", "2")
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    schema = next(line for line in proc.stdout.splitlines() if " schema: " in line)
    assert schema.startswith("FAIL") and f"attribute {key!r}" in schema and "mocagen build" in schema


def test_edited_schema_version_names_both_versions(copy: Path) -> None:
    path = copy / "shards" / "test-00000.h5"
    with h5py.File(path, "r+") as f:
        f.attrs["schema_version"] = 7
    with pytest.raises(ShardError, match=r"test-00000\.h5: schema_version 7, this mocagen reads schema_version 1"):
        open_dataset(copy)
    assert "schema_version 7" in one_line(cli("inspect", str(copy)))


@pytest.mark.parametrize(("key", "value"), [("num_frames", 57), ("split", "test"), ("num_clips", 15)])
def test_edited_manifest_entry_is_refused(copy: Path, key: str, value: Any) -> None:
    m = json.loads((copy / "manifest.json").read_text())
    entry = next(s for s in m["shards"] if s["name"] == "train-00000.h5")
    before = entry[key]
    entry[key] = value
    (copy / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(ShardError) as err:
        open_dataset(copy)
    assert str(err.value).startswith(f"{copy / 'shards' / 'train-00000.h5'}: attribute {key!r}: "
                                     f"expected {value!r} (manifest.json), found {before!r}")


def test_edited_resolution_in_manifest_is_refused(copy: Path) -> None:
    m = json.loads((copy / "manifest.json").read_text())
    m["resolution"] = [224, 256]
    (copy / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(ShardError, match=r"attribute 'height': expected 256 \(manifest.json\), found 224"):
        open_dataset(copy)


def test_intact_copy_reads_like_the_original(copy: Path, smoke_build: Path) -> None:
    a, b = open_dataset(copy)["train"], open_dataset(smoke_build)["train"]
    assert len(a) == len(b) == 56
    np.testing.assert_array_equal(a.read_many([0, 20, 55])["iuv"], b.read_many([0, 20, 55])["iuv"])


# -- hostile files --------------------------------------------------------------------------


def _truncate(p: Path) -> None:
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])


def _empty(p: Path) -> None:
    p.write_bytes(b"")


def _directory(p: Path) -> None:
    p.unlink()
    p.mkdir()


def _garbage(p: Path) -> None:
    p.write_bytes(np.random.default_rng(0).integers(0, 256, p.stat().st_size, dtype=np.uint8).tobytes())


def _symlink_to_other(p: Path) -> None:
    p.unlink()
    p.symlink_to(p.with_name("test-00000.h5"))


def _fifo(p: Path) -> None:
    p.unlink()
    os.mkfifo(p)


def _to_device(p: Path) -> None:
    p.unlink()
    p.symlink_to("/dev/zero")


SHARD_FAULTS = {"truncated": (_truncate, "(truncated, or replaced)"), "empty": (_empty, "found an empty file (0 bytes)"),
                "directory": (_directory, "found a directory"), "garbage": (_garbage, "expected intact data"),
                "FIFO": (_fifo, "found a FIFO (named pipe)"), "link to a device": (_to_device, "found a device"),
                "other shard": (_symlink_to_other, "attribute 'split': expected 'train' (manifest.json), found 'test'")}


@pytest.mark.parametrize("fault", sorted(SHARD_FAULTS))
def test_hostile_shard_is_one_line_everywhere(copy: Path, fault: str) -> None:
    path = copy / "shards" / "train-00000.h5"
    damage, words = SHARD_FAULTS[fault]
    damage(path)
    with pytest.raises(ShardError) as err:
        open_dataset(copy)
    msg = str(err.value)
    assert msg.startswith(f"{path}: ") and words in msg and "mocagen build" in msg and "\n" not in msg
    for cmd in (["inspect", str(copy)], ["preview", str(copy), "--n", "2", "--no-shaded", "--out", str(copy / "p.png")]):
        line = one_line(cli(*cmd))
        assert line.startswith(f"error: {path}: ") and "mocagen build" in line, (cmd, line)
    proc = cli("validate", str(copy), "--sample", "2")
    assert proc.returncode == 1 and "Traceback" not in proc.stderr and "train-00000.h5" in proc.stdout + proc.stderr


MANIFEST_FAULTS = {
    "deleted": (lambda p: p.unlink(), "expected a dataset manifest, found none"),
    "truncated": (lambda p: p.write_text(p.read_text()[:200]), "expected the build's JSON manifest, found unreadable"),
    "not utf-8": (lambda p: p.write_bytes(b"\xff\xfe" + p.read_bytes()), "found unreadable bytes"),
    "a list": (lambda p: p.write_text("[]"), "expected a JSON object, found list"),
    "nested too deeply": (lambda p: p.write_text("[" * 100_000 + "]" * 100_000),
                          "expected the build's JSON manifest, found unreadable"),
    "a directory": (lambda p: (p.unlink(), p.mkdir()), "expected a dataset manifest, found a directory"),
    "a FIFO": (lambda p: (p.unlink(), os.mkfifo(p)), "found a FIFO (named pipe)"),  # a read would wait for a writer
}


@pytest.mark.parametrize("fault", sorted(MANIFEST_FAULTS))
def test_hostile_manifest_is_one_line(copy: Path, fault: str) -> None:
    damage, words = MANIFEST_FAULTS[fault]
    damage(copy / "manifest.json")
    with pytest.raises(ShardError, match=re.escape(words)):
        open_dataset(copy)
    for cmd in ("inspect", "validate"):
        line = one_line(cli(cmd, str(copy)))
        assert words in line and "mocagen build" in line, line
