"""kill -9 of a real ``mocagen build`` driver: its joblib workers exit within seconds and
publish nothing after the kill; a rerun right away finishes the build."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest
from procs import (
    alive,
    descendants,
    free_port,
    run_build,
    slow_recipe,
    start_build,
    start_dask,
    wait_until,
)

from mocagen.files import sha256_file

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").is_file(), reason="needs Linux /proc to find the workers")


def _published(shards: Path) -> dict[str, tuple[int, int]]:
    """Final shard name -> (inode, mtime_ns)."""
    out = {}
    for p in shards.glob("*.h5"):
        try:
            st = p.stat()
        except FileNotFoundError:
            continue
        out[p.name] = (st.st_ino, st.st_mtime_ns)
    return out


def test_workers_exit_with_their_killed_driver(tmp_path: Path, tiny_template_path: Path) -> None:
    recipe = slow_recipe(tmp_path, tiny_template_path)
    shards = tmp_path / "out" / "shards"
    proc = start_build(str(recipe), "--no-progress")
    try:
        # Kill while both workers render: a partial shard exists and not all are done.
        rendering = wait_until(lambda: len(list(shards.glob("*.incomplete"))) >= 2 and len(_published(shards)) >= 1, 90)
        assert rendering, "the build never had two shards in flight"
        workers = descendants(proc.pid)
        assert len(workers) >= 2, workers
        os.kill(proc.pid, signal.SIGKILL)
        killed_at = time.monotonic()
        before = _published(shards)
        proc.wait()
        gone = wait_until(lambda: not any(alive(w) for w in workers), 5.0)
        exit_s = time.monotonic() - killed_at
        assert gone, f"workers still alive 5 s after the driver's kill: {[w for w in workers if alive(w)]}"
        time.sleep(1.0)  # anything a surviving writer would still publish
        after = _published(shards)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert after == before, f"published after the kill: {sorted(set(after.items()) - set(before.items()))}"
    assert len(before) < 12
    print(f"workers gone {exit_s:.2f} s after kill -9 of the driver")
    # The lock died with the driver: a rerun at once resumes and finishes.
    rerun = run_build(str(recipe), "--no-progress")
    assert rerun.returncode == 0, rerun.stderr
    final = _published(shards)
    assert len(final) == 12
    for name in before:  # shards of the killed build are reused, not rewritten
        assert final[name] == before[name]
    assert not list(shards.glob("*.incomplete"))
    for p in shards.glob("*.h5"):
        assert p.stat().st_size > 1000
        assert (shards / (p.name + ".json")).read_text().count(sha256_file(p)) == 1


def test_remote_dask_worker_drops_the_shard_of_a_killed_driver(tmp_path: Path, tiny_template_path: Path) -> None:
    """A dask worker is no child of the driver: it sees the output dir's lock go (within ~1 s)
    and abandons its shard at the next frame batch instead of publishing it."""
    pytest.importorskip("distributed")
    port = free_port()
    sched, worker = start_dask(port)
    recipe = slow_recipe(tmp_path, tiny_template_path, **{"render.resolution": [128, 128]})
    shards = tmp_path / "out" / "shards"
    proc = start_build(str(recipe), "--no-progress", "--scheduler", f"tcp://127.0.0.1:{port}")
    try:
        assert wait_until(lambda: any(shards.glob("*.incomplete")) or proc.poll() is not None, 120)
        assert proc.poll() is None, proc.communicate()[1]
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        before = _published(shards)
        # The lost task stops; its partial file is deleted, nothing is renamed to a final name.
        dropped = wait_until(lambda: not any(shards.glob("*.incomplete")), 10)
        time.sleep(2.0)
        after = _published(shards)
    finally:
        for p in (proc, worker, sched):
            if p.poll() is None:
                p.kill()
                p.wait()
    assert dropped, sorted(p.name for p in shards.glob("*.incomplete"))
    assert after == before, sorted(set(after) - set(before))
