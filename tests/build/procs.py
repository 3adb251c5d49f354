"""Helpers of the process tests: real ``mocagen build`` drivers, their worker processes."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

from stand_ins import smoke_recipe, write_motion

ROOT = Path(__file__).resolve().parents[2]


def mocagen_env() -> dict[str, str]:
    """The environment of a subprocess that imports this checkout's mocagen."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return env


def start_build(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "mocagen", "build", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=mocagen_env())


def run_build(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "mocagen", "build", *args], capture_output=True, text=True,
                          env=mocagen_env(), timeout=timeout)


def slow_recipe(tmp_path: Path, template: Path, **over: object) -> Path:
    """A stub-engine build of ~1,650 frames in 12 shards on 2 joblib workers (~15 s here)."""
    motions = tmp_path / "long"
    motions.mkdir(exist_ok=True)
    for i in range(6):
        write_motion(motions / f"m{i}.npz", 120 + 7 * i, seed=10 + i)
    settings: dict[str, object] = {"sampling.frame_stride": 1, "output.shard_size_mb": 0.3,
                                   "render.resolution": [96, 96], "parallel.workers": 2, "parallel.backend": "local"}
    return smoke_recipe(tmp_path, motions, template, **{**settings, **over})


def descendants(pid: int) -> list[int]:
    """Every live process below ``pid`` (from /proc)."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            stat = _stat(int(entry.name))
            if stat is not None:
                children.setdefault(stat[1], []).append(int(entry.name))
    out, todo = [], [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            out.append(child)
            todo.append(child)
    return out


def _stat(pid: int) -> tuple[str, int] | None:
    """(state, ppid) of a process, None if it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text.rsplit(")", 1)[1].split()
    return fields[0], int(fields[1])


def alive(pid: int) -> bool:
    stat = _stat(pid)
    return stat is not None and stat[0] not in ("Z", "X")


def wait_until(cond: object, timeout: float, step: float = 0.02) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():  # type: ignore[operator]
            return True
        time.sleep(step)
    return False


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def listening(port: int) -> bool:
    try:
        socket.create_connection(("127.0.0.1", port), timeout=1).close()
    except OSError:
        return False
    return True


def start_dask(port: int, nworkers: int = 1) -> tuple[subprocess.Popen[bytes], subprocess.Popen[bytes]]:
    """A ``dask scheduler`` on 127.0.0.1:PORT (up when this returns) and a ``dask worker``
    process of ``nworkers`` single-threaded workers, neither a child of the build driver."""
    env = mocagen_env()
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "env": env}
    sched = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                              "--port", str(port), "--no-dashboard"], **quiet)  # type: ignore[call-overload]
    worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", f"tcp://127.0.0.1:{port}",
                               "--nworkers", str(nworkers), "--nthreads", "1", "--no-dashboard"],
                              **quiet)  # type: ignore[call-overload]
    if not wait_until(lambda: listening(port), 60, step=0.2):
        sched.kill(), worker.kill()
        raise RuntimeError("the dask scheduler never came up")
    return sched, worker
