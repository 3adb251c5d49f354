"""A full disk during a build: one ShardError line naming the file, whichever library
(Python, h5py, HDF5) noticed it, and a worker that survives HDF5's state after it."""

from __future__ import annotations

import errno
import os
import sys
from typing import Any

from mocagen.errors import ShardError

_DISK_FULL = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)


def disk_full_error(exc: BaseException, path: str | os.PathLike[str]) -> ShardError | None:
    """A one-line ShardError naming the file when ``exc`` (or its cause) is a full disk
    (ENOSPC, EDQUOT, EFBIG, also as h5py reports it: an OSError or RuntimeError whose text
    has HDF5's ``errno = 28``); None for any other error."""
    seen: BaseException | None = exc
    while seen is not None:
        text = str(seen)
        if (isinstance(seen, OSError) and seen.errno in _DISK_FULL) or (
                isinstance(seen, (OSError, RuntimeError)) and is_disk_full_text(text)):
            where = getattr(seen, "filename", None) or path
            return ShardError(f"{where}: no space left on device; free space (or build into another output.dir) "
                              "and rerun the same command to resume")
        seen = seen.__cause__ or seen.__context__
    return None


def is_disk_full_text(text: str) -> bool:
    return "No space left on device" in text or "errno = 28" in text or "Disk quota exceeded" in text


def mute_freed_h5py_errors() -> None:
    """After a full disk, every h5py object of the aborted file prints its failed flush
    (a traceback through sys.excepthook, then "Exception ignored" through
    sys.unraisablehook) when freed, some while the error is raised; the shard error says
    it once. Only messages of a full disk are muted."""
    if getattr(sys.unraisablehook, "_mocagen", False):
        return
    prev_unraisable, prev_except = sys.unraisablehook, sys.excepthook

    def unraisable(info: Any) -> None:
        if not is_disk_full_text(str(info.exc_value)):
            prev_unraisable(info)

    def excepthook(kind: type[BaseException], value: BaseException, tb: Any) -> None:
        if not is_disk_full_text(str(value)):
            prev_except(kind, value, tb)

    unraisable._mocagen = True  # type: ignore[attr-defined]
    sys.unraisablehook, sys.excepthook = unraisable, excepthook


_BROKEN: list[BaseException] = []


def keep_broken_file(exc: BaseException) -> None:
    """Keep the h5py objects of a file that failed on a full disk alive (``exc`` holds them
    through its frames): HDF5 crashes (SIGSEGV) freeing them. The process then ends with
    status 1, the status of this error, without the interpreter's teardown."""
    if not _BROKEN:
        import atexit

        atexit.register(_exit_without_teardown)
    _BROKEN.append(exc)


def _exit_without_teardown() -> None:
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(ShardError.exit_code)
