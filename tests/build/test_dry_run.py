"""``build --dry-run`` plans and prints without creating or changing anything on disk, and
``--workers`` obeys the bound of ``parallel.workers``."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from procs import ROOT, mocagen_env, run_build

from mocagen.pipeline.lock import BuildLock


def _tree(path: Path) -> dict[str, tuple[int, int, bytes]]:
    """Every entry below ``path`` (itself included): (mtime ns, mode, bytes of a file)."""
    out = {}
    for p in [path, *sorted(path.rglob("*"))]:
        st = p.lstat()
        out[str(p.relative_to(path))] = (st.st_mtime_ns, st.st_mode, p.read_bytes() if p.is_file() else b"")
    return out


def _lines(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.strip()]


def test_dry_run_into_a_new_dir_creates_nothing(tmp_path: Path, motion_dir: Path, tiny_template_path: Path) -> None:
    from stand_ins import smoke_recipe

    out = tmp_path / "new" / "out"
    recipe = smoke_recipe(tmp_path, motion_dir, tiny_template_path, **{"output.dir": str(out)})
    res = run_build(str(recipe), "--dry-run", "--json")
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["frames"] == 2 * (6 + 10 + 5 + 8 + 4)
    assert not out.exists() and not out.parent.exists()


def test_dry_run_of_builtin_clips_leaves_no_temporary_folder(tmp_path: Path) -> None:
    """recipes/demo.yaml synthesizes its 8 clips: into a temporary folder that is removed."""
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    out = tmp_path / "demo"
    res = subprocess.run([sys.executable, "-m", "mocagen", "build", str(ROOT / "recipes" / "demo.yaml"), "--dry-run",
                          "--set", f"output.dir={out}"], capture_output=True, text=True, timeout=300,
                         env=mocagen_env() | {"TMPDIR": str(scratch)})  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert f"plan for {out}" in res.stdout and "train          7" in res.stdout
    assert not out.exists()
    assert list(scratch.iterdir()) == []


@pytest.mark.parametrize("caches", ["kept", "deleted"])
def test_dry_run_into_a_built_dataset_changes_no_byte(tmp_path: Path, finished_build: tuple[Path, Path, Path],
                                                      caches: str) -> None:  # fmt: skip
    recipe, _motions, built = finished_build
    out = tmp_path / "copy"
    shutil.copytree(built, out, symlinks=True)
    if caches == "deleted":  # clips retargeted in memory, tolerances computed, none written
        shutil.rmtree(out / "inputs")
    before = _tree(out)
    res = run_build(str(recipe), "--dry-run", "--no-progress", "--set", f"output.dir={out}")
    assert res.returncode == 0, res.stderr
    plan_hash = json.loads((out / "plan" / "plan.json").read_text())["plan_hash"]
    assert f"(plan {plan_hash[:12]}," in res.stdout  # the plan it built, planned again
    assert _tree(out) == before


def test_dry_run_is_refused_while_a_build_holds_the_lock(tmp_path: Path, finished_build: tuple[Path, Path, Path]) -> None:
    recipe, _motions, built = finished_build
    out = tmp_path / "copy"
    shutil.copytree(built, out, symlinks=True)
    with BuildLock(out):
        before = _tree(out)
        res = run_build(str(recipe), "--dry-run", "--no-progress", "--set", f"output.dir={out}")
        after = _tree(out)
    lines = _lines(res.stderr)
    assert res.returncode == 1 and len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
    assert lines[0].startswith(f"error: {out}: another mocagen build (pid {os.getpid()}) is building into this output.dir")
    before.pop(".mocagen.lock"), after.pop(".mocagen.lock")  # the holder's heartbeat touches it
    assert after == before


@pytest.mark.parametrize("workers", ["-1", "4097"])
def test_workers_out_of_bounds_is_one_line(tmp_path: Path, motion_dir: Path, tiny_template_path: Path,
                                           workers: str) -> None:  # fmt: skip
    from stand_ins import smoke_recipe

    recipe = smoke_recipe(tmp_path, motion_dir, tiny_template_path)
    for extra in (["--dry-run"], []):
        res = run_build(str(recipe), "--no-progress", "--workers", workers, *extra)
        assert res.returncode == 2 and res.stdout == "", res.stderr
        assert res.stderr == (f"error: {recipe}: --workers: expected an int in 0..4096 (parallel.workers; "
                              f"0 = one per CPU), found {workers}\n")
    assert not (tmp_path / "out").exists()
    assert run_build(str(recipe), "--dry-run", "--workers", "0").returncode == 0
