"""One build per output directory (a flock held by the driver), and output dirs that hold
files of no mocagen build refused unless --force."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from procs import mocagen_env, run_build, slow_recipe, start_build, wait_until
from stand_ins import smoke_recipe

from mocagen.errors import RecipeError
from mocagen.pipeline import build
from mocagen.pipeline.lock import LOCK_NAME, BuildLock, BuildLockedError, DriverLink, lock_held_by
from mocagen.recipe import load_recipe


def _error_lines(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.strip()]


def test_second_build_into_the_same_dir_is_refused(tmp_path: Path, tiny_template_path: Path) -> None:
    recipe = slow_recipe(tmp_path, tiny_template_path)
    out = tmp_path / "out"
    first = start_build(str(recipe), "--no-progress")
    try:
        assert wait_until(lambda: any((out / "shards").glob("*.incomplete")), 90), "the first build never rendered"
        holder = json.loads((out / LOCK_NAME).read_text())
        assert holder["pid"] == first.pid
        for extra in ([], ["--dry-run"]):
            second = run_build(str(recipe), "--no-progress", *extra, timeout=60)
            lines = _error_lines(second.stderr)
            assert second.returncode == 1, second.stderr
            assert len(lines) == 1 and "Traceback" not in second.stderr, second.stderr
            assert str(out) in lines[0] and f"pid {first.pid}" in lines[0], lines[0]
        stdout, stderr = first.communicate(timeout=120)
    finally:
        if first.poll() is None:
            first.kill()
    assert first.returncode == 0, stderr
    check = run_build(str(recipe), "--no-progress", "--json")
    assert check.returncode == 0, check.stderr
    assert json.loads(check.stdout)["frames_rendered"] == 0  # the first build's 12 shards, all whole


def test_refused_build_touches_no_file(tmp_path: Path, motion_dir: Path, tiny_template_path: Path) -> None:
    """A build refused by the lock deletes nothing (not the holder's partial shards) and writes nothing."""
    recipe = smoke_recipe(tmp_path, motion_dir, tiny_template_path)
    out = tmp_path / "out"
    with BuildLock(out) as link:
        assert link.pid == os.getpid() and lock_held_by(link)
        partial = out / "shards" / "train-00000.h5.123-abcdef.incomplete"
        partial.parent.mkdir(parents=True)
        partial.write_bytes(b"x" * 96)
        before = sorted(p.relative_to(out).as_posix() for p in out.rglob("*"))
        res = run_build(str(recipe), "--no-progress", timeout=60)
        assert res.returncode == 1
        assert f"pid {os.getpid()}" in res.stderr and str(out) in res.stderr
        assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*")) == before
        assert partial.read_bytes() == b"x" * 96
        with pytest.raises(BuildLockedError, match=f"pid {os.getpid()}"):
            build(load_recipe(recipe), progress=False)
    assert not lock_held_by(link)  # released on exit; the file stays
    assert (out / LOCK_NAME).is_file()


def test_lock_dies_with_its_holder(tmp_path: Path) -> None:
    """kill -9 of the holder frees the lock; a worker sees the token of the dead driver lose it."""
    out = tmp_path / "out"
    code = f"from mocagen.pipeline.lock import BuildLock; BuildLock({str(out)!r}).acquire(); print('ok', flush=True); input()"
    holder = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                              env=mocagen_env())
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "ok"
        info = json.loads((out / LOCK_NAME).read_text())
        link = DriverLink(info["pid"], info["host"], info["token"], str(out / LOCK_NAME))
        assert lock_held_by(link)
        assert not lock_held_by(DriverLink(info["pid"], info["host"], "another-token", str(out / LOCK_NAME)))
        with pytest.raises(BuildLockedError, match=f"pid {holder.pid}"):
            BuildLock(out).acquire()
        os.kill(holder.pid, signal.SIGKILL)
        holder.wait()
    finally:
        if holder.poll() is None:
            holder.kill()
    assert not lock_held_by(link)
    with BuildLock(out) as mine:
        assert mine.token != link.token


def test_foreign_dir_is_refused_unless_forced(tmp_path: Path, motion_dir: Path, tiny_template_path: Path) -> None:
    recipe = smoke_recipe(tmp_path, motion_dir, tiny_template_path)
    out = tmp_path / "out"
    out.mkdir()
    (out / "thesis.tex").write_text("keep me")
    for extra in ([], ["--dry-run"]):
        res = run_build(str(recipe), "--no-progress", *extra, timeout=60)
        assert res.returncode == 2, res.stderr
        lines = _error_lines(res.stderr)
        assert len(lines) == 1 and "output.dir" in lines[0] and "'thesis.tex'" in lines[0] and "--force" in lines[0]
    assert sorted(p.name for p in out.iterdir()) == ["thesis.tex"]  # nothing written
    with pytest.raises(RecipeError, match="thesis.tex"):
        build(load_recipe(recipe), progress=False)
    res = run_build(str(recipe), "--no-progress", "--force", timeout=120)
    assert res.returncode == 0, res.stderr
    assert (out / "thesis.tex").read_text() == "keep me" and (out / "manifest.json").is_file()
    again = run_build(str(recipe), "--no-progress", timeout=120)  # a mocagen build now: no --force needed
    assert again.returncode == 0, again.stderr


def test_empty_or_missing_dir_needs_no_force(tmp_path: Path, motion_dir: Path, tiny_template_path: Path) -> None:
    (tmp_path / "out").mkdir()
    res = build(load_recipe(smoke_recipe(tmp_path, motion_dir, tiny_template_path)), progress=False)
    assert res.manifest is not None and len(res.manifest["shards"]) >= 2
    other = tmp_path / "b"
    other.mkdir()
    res = build(load_recipe(smoke_recipe(other, motion_dir, tiny_template_path, **{"output.dir": str(other / "x" / "y")})),
                progress=False)
    assert res.manifest is not None and (other / "x" / "y" / LOCK_NAME).is_file()


def test_heartbeat_decides_where_flock_is_not_shared(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A remote worker that found the lock free at its first check (flock not shared between
    machines) trusts the driver's heartbeat: fresh is alive, older than 15 s is gone."""
    from mocagen.pipeline import lock

    monkeypatch.setattr(lock, "HEARTBEAT_S", 0.05)
    with BuildLock(tmp_path / "out") as link:
        path = Path(link.lock_path)
        os.utime(path, (1.0, 1.0))
        assert wait_until(lambda: path.stat().st_mtime > 1e9, 5), "no heartbeat"
    monkeypatch.setitem(lock._STATE, "flock_shared", False)
    assert lock_held_by(link)  # unlocked, but its token and a fresh heartbeat
    os.utime(path, (path.stat().st_atime, path.stat().st_mtime - lock.HEARTBEAT_STALE_S - 1))
    assert not lock_held_by(link)
    monkeypatch.setitem(lock._STATE, "flock_shared", True)
    os.utime(path)
    assert not lock_held_by(link)  # flock is shared: a free lock is a dead driver
