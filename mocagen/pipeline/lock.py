"""One build per output directory, and workers that die with their driver.

``BuildLock(out)`` holds an exclusive ``fcntl.flock`` on ``OUT/.mocagen.lock`` for a
whole build (planning included). The kernel drops the lock when the driver process
ends in any way (``kill -9`` included); the file itself stays (deleting a lock file
lets two processes lock two different inodes). It records the holder's pid, host and
a random token, so a second build is refused with one line naming the pid.

A ``DriverLink`` (pid, host, token, lock path) travels with every worker task.
``guard_driver(link)`` makes a worker process notice its driver's death:

* a worker the driver started itself (joblib/loky, a Dask LocalCluster) asks the kernel
  for a signal when its parent dies (Linux ``PR_SET_PDEATHSIG``) and, everywhere, runs
  a watchdog thread that sees ``os.getppid()`` change; either exits the process at once;
* any other worker (a remote Dask worker) checks every second that the lock is still
  held under the link's token and, if not, abandons the task at its next frame batch.
  Where flock is not shared between machines (an NFS mount with ``local_lock``), seen
  as a free lock at the task's first check, the driver's heartbeat (it touches the lock
  file every 2 s) decides instead: older than ``HEARTBEAT_STALE_S``, the driver is gone.

``ensure_driver(link, name)`` is the last check before a shard is renamed to its
final name, so a worker whose driver is gone never publishes a shard.
"""

from __future__ import annotations

import ctypes
import errno
import fcntl
import json
import os
import secrets
import signal
import socket
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import Any

from mocagen.errors import MocagenError
from mocagen.files import json_loads

LOCK_NAME = ".mocagen.lock"
HEARTBEAT_S = 2.0
HEARTBEAT_STALE_S = 15.0
_PR_SET_PDEATHSIG = 1
_ORPHAN_EXIT = 75


class BuildLockedError(MocagenError):
    """Another build holds the output directory's lock."""


class DriverLostError(MocagenError):
    """The build driver of this worker task is gone; the task stops without publishing."""


@dataclass(frozen=True)
class DriverLink:
    """Who drives a build: pid and host of the driver process, the lock's token and path."""

    pid: int
    host: str
    token: str
    lock_path: str


def _read_holder(fd: int) -> dict[str, Any]:
    try:
        data = json_loads(os.pread(fd, 4096, 0) or b"{}")
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class BuildLock:
    """Exclusive lock of an output directory (created if missing) for one build."""

    def __init__(self, out_dir: Path) -> None:
        self.out_dir = Path(out_dir)
        self.path = self.out_dir / LOCK_NAME
        self.fd: int | None = None
        self.link: DriverLink | None = None
        self._stop = threading.Event()
        self._beat: threading.Thread | None = None

    def acquire(self) -> DriverLink:
        self.out_dir.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            holder = _read_holder(fd)
            os.close(fd)
            if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise
            raise BuildLockedError(self._busy_message(holder)) from None
        link = DriverLink(os.getpid(), socket.gethostname(), secrets.token_hex(8), str(self.path.resolve()))
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps({"pid": link.pid, "host": link.host, "token": link.token}) + "\n").encode(), 0)
        self.fd, self.link = fd, link
        self._stop.clear()
        self._beat = threading.Thread(target=self._heartbeat, args=(fd,), name="mocagen-lock-heartbeat", daemon=True)
        self._beat.start()
        return link

    def check_free(self) -> None:
        """Raise BuildLockedError while another build holds the lock, creating and changing
        nothing (``--dry-run``): a missing lock file is a free lock."""
        try:
            fd = os.open(self.path, os.O_RDONLY | os.O_CLOEXEC)
        except FileNotFoundError:
            return
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
            except OSError as exc:
                if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    raise
                raise BuildLockedError(self._busy_message(_read_holder(fd))) from None
            fcntl.flock(fd, fcntl.LOCK_UN)
        finally:
            os.close(fd)

    def _heartbeat(self, fd: int) -> None:
        while not self._stop.wait(HEARTBEAT_S):
            try:
                os.utime(fd)
            except OSError:
                pass

    def _busy_message(self, holder: dict[str, Any]) -> str:
        pid, host = holder.get("pid"), holder.get("host")
        who = f"pid {pid}" if pid else "a process"
        if host and host != socket.gethostname():
            who += f" on {host}"
        elif isinstance(pid, int) and not _pid_alive(pid):
            who += ", which is gone; its workers are still exiting, retry in a few seconds"
        return (f"{self.out_dir}: another mocagen build ({who}) is building into this output.dir; "
                "wait for it to end or build into another output.dir")

    def release(self) -> None:
        self._stop.set()
        if self._beat is not None:
            self._beat.join(timeout=5)
            self._beat = None
        if self.fd is not None:
            fcntl.flock(self.fd, fcntl.LOCK_UN)
            os.close(self.fd)
            self.fd = None

    def __enter__(self) -> DriverLink:
        return self.acquire()

    def __exit__(self, *_: Any) -> None:
        self.release()


# --- the worker side -------------------------------------------------------------------

_STATE: dict[str, Any] = {"link": None, "child": False, "lost": False, "active": 0, "thread": None,
                          "flock_shared": True}
_STATE_LOCK = threading.Lock()


def lock_state(link: DriverLink) -> tuple[bool, bool, float]:
    """(locked by someone, file names ``link.token``, heartbeat age s) of ``link.lock_path``."""
    try:
        fd = os.open(link.lock_path, os.O_RDONLY | os.O_CLOEXEC)
    except OSError:
        return False, False, float("inf")
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
            locked = False
            fcntl.flock(fd, fcntl.LOCK_UN)
        except OSError:
            locked = True
        return locked, _read_holder(fd).get("token") == link.token, time.time() - os.fstat(fd).st_mtime
    finally:
        os.close(fd)


def lock_held_by(link: DriverLink) -> bool:
    """True while ``link``'s driver holds its lock: locked under its token (or, where flock
    is not shared between machines, a fresh heartbeat under its token)."""
    locked, ours, age_s = lock_state(link)
    if not ours:
        return False  # gone, or another build took the directory over
    if locked:
        return True
    return not _STATE["flock_shared"] and age_s < HEARTBEAT_STALE_S


def driver_alive(link: DriverLink) -> bool:
    if link.pid == os.getpid():
        return True
    if _STATE["child"] and _STATE["link"] == link:
        return os.getppid() == link.pid
    return lock_held_by(link)


def _exit_if_orphaned(signum: int = 0, frame: FrameType | None = None) -> None:
    link = _STATE["link"]
    if link is not None and _STATE["child"] and os.getppid() != link.pid:
        os._exit(_ORPHAN_EXIT)


def _set_parent_death_signal() -> None:
    """Linux: SIGUSR1 when the parent dies; the handler exits if we really were orphaned
    (the kernel also sends it when the *thread* that forked us ends)."""
    if not sys.platform.startswith("linux") or threading.current_thread() is not threading.main_thread():
        return
    if signal.getsignal(signal.SIGUSR1) not in (signal.SIG_DFL, _exit_if_orphaned):
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        signal.signal(signal.SIGUSR1, _exit_if_orphaned)
        libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGUSR1), 0, 0, 0)
    except (OSError, AttributeError, ValueError):
        return


def _watch() -> None:
    while True:
        time.sleep(0.25 if _STATE["child"] else 1.0)
        link = _STATE["link"]
        if link is None:
            continue
        if _STATE["child"]:
            _exit_if_orphaned()
        elif _STATE["active"] and not lock_held_by(link):
            _STATE["lost"] = True


def guard_driver(link: DriverLink | None) -> None:
    """Start watching ``link``'s driver from this worker process (no-op in the driver)."""
    if link is None or link.pid == os.getpid():
        return
    with _STATE_LOCK:
        if _STATE["link"] != link:
            child = os.getppid() == link.pid and link.host == socket.gethostname()
            # The driver has just sent this task: a free lock now means flock is not shared.
            shared = child or link.host == socket.gethostname() or lock_state(link)[0]
            _STATE.update(link=link, child=child, lost=False, flock_shared=shared)
            if child:
                _set_parent_death_signal()
        _STATE["active"] += 1
        if _STATE["thread"] is None:
            watch = threading.Thread(target=_watch, name="mocagen-driver-watch", daemon=True)
            watch.start()
            _STATE["thread"] = watch
    _exit_if_orphaned()  # the driver may have died before the signal was set up


def release_driver(link: DriverLink | None) -> None:
    """A task of ``link`` ended in this process (the watchdog idles without tasks)."""
    if link is None or link.pid == os.getpid():
        return
    with _STATE_LOCK:
        _STATE["active"] = max(0, _STATE["active"] - 1)


def check_driver(link: DriverLink | None, name: str) -> None:
    """Raise DriverLostError when the watchdog found ``link``'s driver gone (cheap)."""
    if link is not None and _STATE["lost"] and _STATE["link"] == link:
        raise DriverLostError(f"{name}: the build driver (pid {link.pid} on {link.host}) is gone; shard abandoned")


def ensure_driver(link: DriverLink | None, name: str) -> None:
    """Raise DriverLostError unless ``link``'s driver is alive now (before publishing)."""
    if link is not None and not driver_alive(link):
        _STATE["lost"] = _STATE["link"] == link
        _exit_if_orphaned()
        raise DriverLostError(f"{name}: the build driver (pid {link.pid} on {link.host}) is gone; shard not published")
