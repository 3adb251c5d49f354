"""Progress of a build: workers write the frames each shard job has done into
``shards/.progress/NAME`` (``ProgressFile``); the driver sums them with the finished
jobs into one line, frames/s and the ETA (``Progress``), on any backend that shares the
output directory, and appends the counts to ``build_timeline.csv`` (``tick``).
"""

from __future__ import annotations

import os
import sys
import threading
import time
from pathlib import Path
from typing import Any

from mocagen.pipeline.lock import DriverLink, check_driver
from mocagen.pipeline.worker import rss_mb
from mocagen.shards.schema import SHARD_DIR

PROGRESS_DIR = ".progress"
TIMELINE_NAME = "build_timeline.csv"
TIMELINE_EVERY_S = 30.0


class ProgressFile:
    """A worker's side: the frames one shard job has written so far, in
    ``shards/.progress/NAME`` (at most every 0.5 s), and the job's peak memory. Every
    call checks that the build driver is still alive (``lock.check_driver``)."""

    def __init__(self, path: Path, driver: DriverLink | None = None) -> None:
        self.path = path
        self.driver = driver
        self.frames = 0
        self.last = 0.0
        self.peak_rss_mb = rss_mb()
        path.parent.mkdir(parents=True, exist_ok=True)

    def add(self, n: int) -> None:
        check_driver(self.driver, self.path.name)
        self.frames += n
        now = time.monotonic()
        if now - self.last > 0.5:
            self.last = now
            self.peak_rss_mb = max(self.peak_rss_mb, rss_mb())
            try:
                self.path.write_text(str(self.frames))
            except OSError:
                pass

    def done(self) -> None:
        self.path.unlink(missing_ok=True)


class Progress:
    """A one-line progress display: frames done / planned, frames/s, ETA, shards."""

    def __init__(self, total_frames: int, total_shards: int, out_dir: Path, enabled: bool = True) -> None:
        self.total, self.shards = total_frames, total_shards
        self.progress_dir = out_dir / SHARD_DIR / PROGRESS_DIR
        self.enabled = enabled
        self.done_frames = 0
        self.reused_frames = 0
        self.done_shards = 0
        self.t0 = time.monotonic()
        self.last_print = 0.0
        self.tty = sys.stderr.isatty()

    def shard_done(self, result: dict[str, Any], planned: int) -> None:
        self.done_shards += 1
        if result.get("status") == "reused":
            self.reused_frames += planned
        self.done_frames += planned
        self.show(force=True)

    def _in_flight(self) -> int:
        n = 0
        if self.progress_dir.is_dir():
            for p in self.progress_dir.iterdir():
                try:
                    n += int(p.read_text() or 0)
                except (OSError, ValueError):
                    pass
        return n

    def counts(self) -> tuple[int, int]:
        """(frames done, of them rendered by this run rather than reused)."""
        done = min(self.total, self.done_frames + self._in_flight())
        return done, max(done - self.reused_frames, 0)

    def line(self) -> str:
        done = min(self.total, self.done_frames + self._in_flight())
        elapsed = max(time.monotonic() - self.t0, 1e-6)
        rendered = max(done - self.reused_frames, 0)
        fps = rendered / elapsed
        left = self.total - done
        eta = "?" if fps <= 0 else _hms(left / fps)
        pct = 100.0 * done / max(self.total, 1)
        return (f"build: {done}/{self.total} frames ({pct:5.1f}%), {fps:6.1f} frames/s, ETA {eta}, "
                f"shards {self.done_shards}/{self.shards}")

    def show(self, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if not force and now - self.last_print < (1.0 if self.tty else 10.0):
            return
        self.last_print = now
        end = "\r" if self.tty else "\n"
        sys.stderr.write(self.line() + end)
        sys.stderr.flush()

    def finish(self) -> None:
        if self.enabled and self.tty:
            sys.stderr.write("\n")


def _hms(seconds: float) -> str:
    s = int(seconds)
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


def tick(bar: Progress, stop: threading.Event, timeline: Path) -> None:
    """Refresh the progress line; at the start, every TIMELINE_EVERY_S and at the end append
    (unix time, driver pid, frames done of this run's shards, frames rendered by this run)
    to ``timeline`` (a resumed build appends to the same file: frames/s over the whole build)."""
    last = time.monotonic()
    sample_timeline(bar, timeline)
    while True:
        stopped = stop.wait(1.0)
        bar.show()
        if stopped or time.monotonic() - last >= TIMELINE_EVERY_S:
            last = time.monotonic()
            sample_timeline(bar, timeline)
        if stopped:
            return


def sample_timeline(bar: Progress, timeline: Path) -> None:
    done, rendered = bar.counts()
    try:
        new = not timeline.exists()
        with open(timeline, "a") as fh:
            fh.write(("unix_s,pid,frames_done,frames_rendered\n" if new else "")
                     + f"{time.time():.1f},{os.getpid()},{done},{rendered}\n")
    except OSError:
        pass  # a full disk shows up where the shards are written
