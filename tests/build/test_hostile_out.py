"""Hostile things in a finished output.dir: entries of the wrong kind are refused in one line
before any work; damaged shards, records and plan files are repaired by rerunning the build."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from procs import mocagen_env, run_build
from stand_ins import smoke_recipe

from mocagen.files import sha256_file


@pytest.fixture(scope="module")
def finished(finished_build: tuple[Path, Path, Path]) -> tuple[Path, Path]:
    """(motion folder, output.dir) of the finished stub build."""
    return finished_build[1], finished_build[2]


def _copy(finished: tuple[Path, Path], tmp_path: Path, tiny_template_path: Path) -> tuple[Path, Path]:
    motions, built = finished
    out = tmp_path / "out"
    shutil.copytree(built, out)
    return smoke_recipe(tmp_path, motions, tiny_template_path), out


def _to_dir(p: Path) -> None:
    p.unlink()
    p.mkdir()


def _to_file(p: Path) -> None:
    shutil.rmtree(p)
    p.write_text("x")


MISPLACED: dict[str, tuple[str, Callable[[Path], None], str]] = {
    "lock is a directory": (".mocagen.lock", _to_dir, "a file"),
    "manifest is a directory": ("manifest.json", _to_dir, "a file"),
    "shards is a file": ("shards", _to_file, "a directory"),
    "shard is a directory": ("shards/train-00000.h5", _to_dir, "a file"),
    "plan is a file": ("plan", _to_file, "a directory"),
}


@pytest.mark.parametrize("case", sorted(MISPLACED))
@pytest.mark.parametrize("dry_run", [False, True], ids=["build", "dry-run"])
def test_entry_of_the_wrong_kind_is_one_line(finished: tuple[Path, Path], tmp_path: Path, tiny_template_path: Path,
                                             case: str, dry_run: bool) -> None:
    recipe, out = _copy(finished, tmp_path, tiny_template_path)
    name, damage, want = MISPLACED[case]
    damage(out / name)
    before = sorted(str(p.relative_to(out)) for p in out.rglob("*"))
    res = run_build(str(recipe), "--no-progress", *(["--dry-run"] if dry_run else []))
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
    found = "a file" if want == "a directory" else "a directory"
    assert lines[0] == (f"error: {recipe}: output.dir: expected {want} at {out / name} (a build writes it), found "
                        f"{found}; move it away and rerun the same command, or build into another output.dir")
    assert sorted(str(p.relative_to(out)) for p in out.rglob("*")) == before


SPECIAL = ["manifest.json", "build_log.json", "plan/plan.json", "plan/sequences.csv", "shards/train-00000.h5.json",
           "inputs/clips/stray.npz"]  # fmt: skip


@pytest.mark.parametrize("name", SPECIAL)
def test_fifo_in_the_build_tree_is_one_line_not_a_wait(finished: tuple[Path, Path], tmp_path: Path,
                                                       tiny_template_path: Path, name: str) -> None:  # fmt: skip
    """A FIFO where a build keeps a file would make a read or a write wait for another process:
    build, dry run and validate refuse it in one line, within seconds, and change nothing."""
    recipe, out = _copy(finished, tmp_path, tiny_template_path)
    (out / name).unlink(missing_ok=True)
    os.mkfifo(out / name)
    before = sorted(str(p.relative_to(out)) for p in out.rglob("*"))
    for args in ([str(recipe), "--no-progress"], [str(recipe), "--no-progress", "--dry-run"]):
        res = run_build(*args, timeout=60)
        lines = res.stderr.strip().splitlines()
        assert res.returncode == 2 and len(lines) == 1, res.stderr
        assert lines[0] == (f"error: {recipe}: output.dir: expected a file at {out / name} (a build writes it), found "
                            "a FIFO (named pipe); move it away and rerun the same command, or build into another output.dir")  # fmt: skip
    res = subprocess.run([sys.executable, "-m", "mocagen", "validate", str(out)], capture_output=True, text=True,
                         env=mocagen_env(), timeout=60)  # fmt: skip
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 1 and len(lines) == 1, res.stderr
    assert lines[0].startswith(f"error: {out / name}: expected a file (a build writes it), found a FIFO (named pipe); "
                               "move it away; repair: run 'mocagen build RECIPE")  # fmt: skip
    assert sorted(str(p.relative_to(out)) for p in out.rglob("*")) == before
    (out / name).unlink()  # the FIFO moved away, the build repairs the directory
    if name != "inputs/clips/stray.npz":
        res = run_build(str(recipe), "--no-progress")
        assert res.returncode == 0, res.stderr
        assert (out / name).is_file()


def _garbage(p: Path) -> None:
    p.write_bytes(b"\x00garbage" * 10)


def _truncate(p: Path) -> None:
    p.write_bytes(p.read_bytes()[:4096])


def _edit_without_record(p: Path) -> None:
    """An attribute edited with h5py and the shard's record deleted: only the manifest knows."""
    import h5py

    with h5py.File(p, "r+") as f:
        f.attrs["split"] = "test"
    p.with_name(p.name + ".json").unlink()


REPAIRED: dict[str, tuple[str, Callable[[Path], None]]] = {
    "shard edited, record deleted": ("shards/train-00000.h5", _edit_without_record),
    "shard truncated": ("shards/train-00000.h5", _truncate),
    "shard garbage": ("shards/train-00000.h5", _garbage),
    "shard record garbage": ("shards/train-00000.h5.json", _garbage),
    "shard record deleted": ("shards/train-00000.h5.json", Path.unlink),
    "manifest garbage": ("manifest.json", _garbage),
    "manifest deleted": ("manifest.json", Path.unlink),
}


@pytest.mark.parametrize("case", sorted(REPAIRED))
def test_rerun_repairs(finished: tuple[Path, Path], tmp_path: Path, tiny_template_path: Path, case: str) -> None:
    recipe, out = _copy(finished, tmp_path, tiny_template_path)
    want = (out / "manifest.json").read_bytes()
    name, damage = REPAIRED[case]
    damage(out / name)
    res = run_build(str(recipe), "--no-progress")
    assert res.returncode == 0, res.stderr
    assert (out / "manifest.json").read_bytes() == want
    for s in json.loads(want)["shards"]:
        assert sha256_file(out / "shards" / s["name"]) == s["sha256"]


@pytest.mark.parametrize("write_test", [True, False], ids=["build", "dry-run"])
def test_output_dir_under_a_file_names_the_file(tmp_path: Path, write_test: bool) -> None:
    from mocagen.pipeline.outdir import unwritable

    (tmp_path / "afile").write_text("")
    assert unwritable(tmp_path / "afile" / "sub" / "out", write_test) == f"not creatable: {tmp_path / 'afile'} is a file, not a directory"
    assert unwritable(tmp_path / "new" / "out", write_test) is None
