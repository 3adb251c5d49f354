"""An unreachable or dying dask scheduler is one line on stderr within seconds, exit 1."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest
from procs import free_port, run_build, slow_recipe, start_build, start_dask, wait_until

pytest.importorskip("distributed")


def _lines(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.strip()]


def test_unreachable_scheduler_is_one_line(tmp_path: Path, motion_dir: Path, tiny_template_path: Path) -> None:
    from stand_ins import smoke_recipe

    recipe = smoke_recipe(tmp_path, motion_dir, tiny_template_path)
    address = f"tcp://127.0.0.1:{free_port()}"  # nobody listens there
    t0 = time.monotonic()
    res = run_build(str(recipe), "--no-progress", "--scheduler", address, timeout=60)
    seconds = time.monotonic() - t0
    lines = _lines(res.stderr)
    assert res.returncode == 1, res.stderr
    assert len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
    assert lines[0].startswith(f"error: {address}: cannot reach the dask scheduler"), lines[0]
    assert seconds < 20, f"took {seconds:.1f} s"
    print(f"unreachable scheduler reported in {seconds:.1f} s")


def test_bad_scheduler_address_is_one_line(tmp_path: Path, motion_dir: Path, tiny_template_path: Path) -> None:
    from stand_ins import smoke_recipe

    recipe = smoke_recipe(tmp_path, motion_dir, tiny_template_path)
    res = run_build(str(recipe), "--no-progress", "--scheduler", "localhost:99999", timeout=60)
    assert res.returncode == 2, res.stderr
    assert _lines(res.stderr) == [f"error: {recipe}: parallel.scheduler (--scheduler): expected tcp://HOST:PORT, "
                                  "found 'localhost:99999'"]


@pytest.mark.parametrize("address", ["localhost:8786", "tcp://host", "http://host:8786", "tcp://host:99999"])
def test_bad_scheduler_in_the_recipe_names_the_file(tmp_path: Path, motion_dir: Path, tiny_template_path: Path,
                                                    address: str) -> None:
    """Refused when the recipe is loaded, so --dry-run catches it too, naming the recipe file."""
    from stand_ins import smoke_recipe

    recipe = smoke_recipe(tmp_path, motion_dir, tiny_template_path)
    res = run_build(str(recipe), "--no-progress", "--dry-run", "--set", f"parallel.scheduler={address}", timeout=60)
    assert res.returncode == 2, res.stderr
    assert _lines(res.stderr) == [f"error: {recipe}: parallel.scheduler: expected null or an address like "
                                  f"tcp://HOST:PORT, found {address!r}"]


def test_dying_scheduler_is_one_line(tmp_path: Path, tiny_template_path: Path) -> None:
    """kill -9 of the scheduler mid-build: the driver says so in one line, soon; the
    worker whose driver then ended publishes nothing more."""
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    sched, worker = start_dask(port)
    recipe = slow_recipe(tmp_path, tiny_template_path)
    shards = tmp_path / "out" / "shards"
    proc = None
    try:
        proc = start_build(str(recipe), "--no-progress", "--scheduler", address)
        assert wait_until(lambda: any(shards.glob("*.incomplete")) or proc.poll() is not None, 120)
        assert proc.poll() is None, proc.communicate()[1]
        os.kill(sched.pid, signal.SIGKILL)
        t0 = time.monotonic()
        _, stderr = proc.communicate(timeout=60)
        seconds = time.monotonic() - t0
        published = sorted(p.name for p in shards.glob("*.h5"))
        time.sleep(3.0)  # the worker's watchdog sees the lock go and drops its shard
        assert sorted(p.name for p in shards.glob("*.h5")) == published
    finally:
        for p in (proc, worker, sched):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()
    lines = _lines(stderr)
    assert proc.returncode == 1, stderr
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    assert lines[0].startswith(f"error: {address}: lost the dask scheduler"), lines[0]
    assert seconds < 20, f"took {seconds:.1f} s"
    print(f"lost scheduler reported {seconds:.1f} s after its kill")
