"""User-facing errors. The CLI prints ``str(err)`` as one line and exits non-zero.

Every message names the file, the place in it, what was expected and what was
found, e.g. ``data/walk_01.bvh:212: MOTION declares 'Frames: 240' but 238
frame lines were read.``
"""

from __future__ import annotations

import contextlib
import os
import signal
from collections.abc import Iterator
from typing import Any


class MocagenError(Exception):
    """Base class of every error mocagen raises on purpose."""

    exit_code = 1


class InputFileError(MocagenError):
    """An input file (motion, identity bank, template, image) is unreadable or malformed.

    ``InputFileError(path, where, expected, found, hint=None)`` formats as
    ``path:where: expected EXPECTED, found FOUND. HINT``.
    """

    exit_code = 2

    def __init__(
        self,
        path: str | os.PathLike[str],
        where: Any = None,
        expected: str | None = None,
        found: Any = None,
        hint: str | None = None,
    ) -> None:
        self.path = os.fspath(path)
        self.where = where
        self.expected = expected
        self.found = found
        self.hint = hint
        super().__init__(self._format())

    def _format(self) -> str:
        head = self.path if self.where in (None, "") else f"{self.path}:{self.where}"
        if self.expected is None and self.found is None:
            body = "unreadable"
        elif self.expected is None:
            body = f"{self.found}"
        else:
            body = f"expected {self.expected}, found {self.found}"
        msg = f"{head}: {body}"
        if self.hint:
            msg += f". {self.hint}"
        return msg


class RecipeError(MocagenError):
    """A recipe key is unknown, mistyped or has a wrong value."""

    exit_code = 2


class TemplateError(MocagenError):
    """The body template file is missing, stale or inconsistent."""


class RenderError(MocagenError):
    """No GL platform could be created, or a frame could not be rendered."""


class ShardError(MocagenError):
    """A shard or dataset directory is missing, corrupt or of another schema version."""


class DependencyError(MocagenError):
    """An optional dependency needed for this feature is not installed."""


def first_line(exc: BaseException) -> str:
    """An exception's message cut to its first line (its class name when it has none), for
    one-line errors that quote a library's multi-line text."""
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def require(module: str, extra: str, what: str) -> Any:
    """Import ``module`` lazily, raising a DependencyError with an install hint."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise DependencyError(
            f"{what} needs the Python package '{module}' ({exc}); "
            f"install it with: pip install 'mocagen[{extra}]'"
        ) from exc


@contextlib.contextmanager
def sigint_held() -> Iterator[None]:
    """Block SIGINT in this thread while it starts worker processes (build, loader workers).

    Ctrl-C goes to the whole process group. A worker still starting (importing, or a forked
    loader worker before its loop) would print a KeyboardInterrupt traceback of its own, and
    no code of ours runs there yet to stop it. A signal mask is inherited by the threads and
    processes started under it (through fork and exec), so the workers, and the threads that
    restart them, never take SIGINT: the driver alone does, and stopping the driver stops its
    workers. A Ctrl-C meanwhile is not lost: it waits for the block to lift, or another thread
    of the driver takes it.

    multiprocessing's resource tracker unblocks SIGINT in the thread that starts it (Python
    3.11-3.13): a caller whose workers start one starts it first (``executors._starting_workers``).
    """
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)
