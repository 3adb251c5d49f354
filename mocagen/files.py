"""Publishing files atomically, hashing them, and parsing the JSON in them.

Every file mocagen publishes (shards and their sidecars, manifests, plan files, caches,
templates, checkpoints, reports) goes through this module, so a reader never sees a
half-written file under its final name, even after a crash or power loss:

1. write to a temporary file in the same directory (``NAME.PID-RANDOM.incomplete``,
   so two writers of one path never share a temporary file);
2. flush and fsync it;
3. ``os.replace`` it over ``NAME`` (atomic within a directory);
4. fsync the directory, so the rename itself survives a crash.

On an exception nothing is published: the temporary file is removed and a file
already under ``NAME`` is left as it was.

``NAME`` a symbolic link: the file it points to is replaced and the link is kept. ``NAME``
a device, pipe or socket (``--json /dev/stdout``): written in place, as there is no file to
replace. ``NAME`` a directory: ``IsADirectoryError``.

``write_atomic(path, data)`` writes bytes or text; ``atomic_path(path)`` yields the
temporary path for writers that need a file name (``torch.save``, ``np.savez``,
h5py); ``publish(tmp, path)`` is steps 2-4 for a file written elsewhere (the shard
writer names its own partial files); ``sha256_file(path)`` hashes a file; ``json_loads``
parses the JSON of a file that may be damaged or hostile. This module imports only the
standard library.
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import secrets
import stat
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

INCOMPLETE_SUFFIX = ".incomplete"


def sha256_file(path: str | os.PathLike[str], block: int = 1 << 20) -> str:
    """Hex sha256 of the file's bytes (read in 1 MiB blocks)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while chunk := fh.read(block):
            h.update(chunk)
    return h.hexdigest()


def json_loads(text: str | bytes) -> Any:
    """``json.loads``, except that a document nested deeper than the parser can follow (json
    raises RecursionError, e.g. at 100,000 '[') is a ``json.JSONDecodeError`` like any other
    malformed JSON, so each reader names the file in its one-line error."""
    try:
        return json.loads(text)
    except RecursionError:
        doc = text if isinstance(text, str) else text.decode("utf-8", "replace")
        raise json.JSONDecodeError("arrays or objects nested too deeply", doc, 0) from None


def not_a_file(path: str | os.PathLike[str]) -> str:
    """What stands at ``path`` when it is not a regular file, for an error's 'found' part:
    "a directory", "a FIFO (named pipe)", "a device", "a socket", "a symbolic link that loops or
    points nowhere" or "no such file"."""
    p = os.fspath(path)
    try:
        mode = os.stat(p).st_mode
    except OSError:
        return "a symbolic link that loops or points nowhere" if os.path.islink(p) else "no such file"
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "a regular file"


def read_regular(path: str | os.PathLike[str]) -> bytes:
    """The bytes of the regular file at ``path``. A FIFO, device or socket there is an OSError
    (EINVAL) naming ``path``, raised at once: it is opened without blocking and checked before
    a byte is read, where ``open`` of a FIFO would wait for a writer."""
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise OSError(errno.EINVAL, f"expected a regular file, found {not_a_file(path)}", os.fspath(path))
        os.set_blocking(fd, True)
        with os.fdopen(fd, "rb") as fh:
            fd = -1  # closed by fh
            return fh.read()
    finally:
        if fd >= 0:
            os.close(fd)


def special_files(root: str | os.PathLike[str], names: list[str] | None = None) -> list[Path]:
    """The FIFOs, sockets and devices (a link followed to one too) at ``root/NAME`` for each of
    ``names`` (default: every entry of ``root``) and anywhere below those that are directories,
    in walk order (a directory's files by name, then its subdirectories). Reading or writing
    one would wait for another process (a FIFO without a writer); only names are listed and
    stat-ed here, nothing is opened."""
    top = Path(root)
    paths = []
    for name in sorted(os.listdir(top)) if names is None else names:
        p = top / name
        if p.is_dir() and not p.is_symlink():
            for base, dirs, files in os.walk(p):
                dirs.sort()
                paths += [Path(base) / f for f in sorted(files)]
        else:
            paths.append(p)
    return [p for p in paths if _is_special(p)]


def _is_special(path: Path) -> bool:
    try:
        mode = os.stat(path).st_mode
    except OSError:  # missing, or a link that leads nowhere
        return False
    return not (stat.S_ISREG(mode) or stat.S_ISDIR(mode))


def fsync_dir(path: str | os.PathLike[str]) -> None:
    """fsync a directory so a rename inside it survives a crash (no-op where unsupported)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def fsync_file(path: str | os.PathLike[str]) -> None:
    """fsync a file written (and closed) by someone else: its bytes reach the disk."""
    fd = os.open(path, os.O_RDWR)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def temp_path(path: str | os.PathLike[str], suffix: str = "") -> Path:
    """A fresh temporary name next to ``path``: ``NAME.PID-RANDOM.incomplete`` + ``suffix``."""
    p = Path(path)
    return p.with_name(f"{p.name}.{os.getpid()}-{secrets.token_hex(3)}{INCOMPLETE_SUFFIX}{suffix}")


def publish(tmp: str | os.PathLike[str], path: str | os.PathLike[str]) -> None:
    """Make the finished file ``tmp`` the file ``path``: fsync it, rename it over
    ``path`` (same directory), fsync the directory."""
    fsync_file(tmp)
    os.replace(tmp, path)
    fsync_dir(Path(path).parent)


def destination(path: str | os.PathLike[str]) -> tuple[Path, bool]:
    """Where a write of ``path`` goes, and whether it is a file to publish atomically
    (False: a device, pipe or socket, written in place). A symbolic link is followed to
    its file; a directory raises ``IsADirectoryError``."""
    p = Path(path)
    try:
        mode = p.stat().st_mode
    except FileNotFoundError:
        mode = None
    if mode is not None and stat.S_ISDIR(mode):
        raise IsADirectoryError(21, "expected a file name to write, found a directory", os.fspath(path))
    if mode is not None and not stat.S_ISREG(mode):
        return p, False  # /dev/stdout through a pipe: its link leads nowhere to rename
    return (Path(os.path.realpath(p)) if p.is_symlink() else p), True


@contextmanager
def atomic_path(path: str | os.PathLike[str], suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path next to ``path``; after a clean ``with`` block the file
    written there is published as ``path`` (see :func:`publish`). On an exception it
    is removed and ``path`` is untouched. ``suffix`` ends the temporary name, for
    writers that append an extension otherwise (``np.savez`` and ``.npz``). Links,
    devices and directories: see :func:`destination`."""
    path, is_file = destination(path)
    if not is_file:
        try:
            yield path
        except OSError as exc:
            if exc.filename is None:  # a write to /dev/full names no file
                raise OSError(exc.errno, exc.strerror, os.fspath(path)) from exc
            raise
        return
    tmp = temp_path(path, suffix)
    try:
        yield tmp
        publish(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        if exc.filename is None or os.fspath(exc.filename) == os.fspath(tmp):  # name the file asked for
            raise OSError(exc.errno, exc.strerror, os.fspath(path)) from exc
        raise
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_atomic(path: str | os.PathLike[str], data: bytes | str, encoding: str = "utf-8") -> Path:
    """Write ``data`` (bytes, or text encoded with ``encoding``) to ``path`` atomically;
    returns ``path``. Text is written as is (no newline translation)."""
    blob = data.encode(encoding) if isinstance(data, str) else bytes(data)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(blob)
    return Path(path)
