"""Ctrl-C during a parallel build: the driver alone takes SIGINT, prints "Aborted." and exits
130; its workers print nothing and are gone; the rerun resumes."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from stand_ins import smoke_recipe, write_motion

from mocagen.errors import sigint_held
from mocagen.pipeline.executors import run_local

MOCAGEN = str(Path(sys.executable).with_name("mocagen"))
needs_proc = pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads signal masks from /proc (Linux)")


def _blocked_signals(_: object) -> int:
    """The calling process's blocked-signal mask (bit n-1 is signal n), read in a worker."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("SigBlk:"):
            return int(line.split()[1], 16)
    raise AssertionError("no SigBlk line")


def _children(pid: int) -> list[int]:
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout
    return [int(p) for p in out.split()]


def _workers(pid: int) -> list[int]:
    """The driver's worker processes (its resource trackers left out)."""
    found = []
    for c in _children(pid):
        try:
            cmd = Path(f"/proc/{c}/cmdline").read_bytes()
        except OSError:
            continue
        if b"resource_tracker import main" not in cmd:
            found.append(c)
    return found


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    status = Path(f"/proc/{pid}/status")
    return not (status.exists() and "\nState:\tZ" in status.read_text())


@needs_proc
def test_workers_start_with_sigint_blocked_and_the_driver_unblocked() -> None:
    masks = list(run_local(_blocked_signals, list(range(4)), workers=2))
    assert len(masks) == 4
    assert all(m & (1 << (signal.SIGINT - 1)) for m in masks), [hex(m) for m in masks]
    assert signal.SIGINT not in signal.pthread_sigmask(signal.SIG_BLOCK, set())


def test_a_sigint_while_workers_start_is_delivered_after() -> None:
    reached = False
    with pytest.raises(KeyboardInterrupt):
        with sigint_held():
            signal.pthread_kill(threading.main_thread().ident or 0, signal.SIGINT)
            time.sleep(0.05)
            reached = True
    assert reached
    assert signal.SIGINT not in signal.pthread_sigmask(signal.SIG_BLOCK, set())


@needs_proc
@pytest.mark.parametrize("backend, when", [("local", "start"), ("local", "shard"), ("dask", "start"), ("dask", "shard")])
def test_ctrl_c_is_one_line(tmp_path: Path, tiny_template_path: Path, backend: str, when: str) -> None:
    """SIGINT to the whole process group, as a terminal's Ctrl-C sends it: the moment the
    workers exist (still importing), or once the first shard is written."""
    if backend == "dask":
        pytest.importorskip("distributed")
    motions = tmp_path / "motions"
    motions.mkdir()
    for i in range(8):
        write_motion(motions / f"m{i}.npz", 60, seed=i)
    recipe = smoke_recipe(tmp_path, motions, tiny_template_path, **{"sampling.frame_stride": 1,
                                                                     "output.shard_size_mb": 0.1})
    shards = tmp_path / "out" / "shards"
    args = [MOCAGEN, "build", str(recipe), "--no-progress", "--workers", "2", "--backend", backend]
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True)
    sent, workers = False, []
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        workers = _workers(proc.pid)
        ready = len(workers) >= 2 if when == "start" else shards.is_dir() and any(shards.glob("*.h5"))
        if ready:
            os.killpg(proc.pid, signal.SIGINT)
            sent = True
            break
        time.sleep(0.01)
    _, err = proc.communicate(timeout=60)
    assert sent, f"the build ended before it could be interrupted: {err}"
    assert proc.returncode == 130, err
    assert err.strip().splitlines() == ["Aborted."], err
    time.sleep(1.0)
    left = [p for p in workers if _alive(p)]
    for p in left:
        os.kill(p, signal.SIGKILL)
    assert not left, f"workers still running after the driver exited: {left}"
    assert not (tmp_path / "out" / "manifest.json").exists()
    rerun = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stderr
    assert (tmp_path / "out" / "manifest.json").exists()
