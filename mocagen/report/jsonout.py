"""``--json`` output: stdout carries the JSON and nothing else.

Libraries print on stdout: Warp's banner ("Warp 1.20.1 initialized ...", pulled in
through anny), and C libraries write to file descriptor 1 directly. While a ``--json``
command runs, :class:`JsonOutput` points descriptor 1 and ``sys.stdout`` at stderr,
so every such print lands there; the command's JSON goes to the real stdout through
:meth:`JsonOutput.emit`. Commands print one JSON document, or JSON lines (one object
per input file or image) where their help says so.
"""

from __future__ import annotations

import contextlib
import ctypes
import json
import os
import sys
from collections.abc import Callable
from typing import IO, Any

import click


def _flush_c_stdio() -> None:
    """Flush C stdio buffers, so text a C library printed under the redirect goes to stderr."""
    with contextlib.suppress(Exception):
        ctypes.CDLL(None).fflush(None)


class JsonOutput:
    """``with JsonOutput(as_json) as out: ... out.emit(doc)``; a no-op redirect when
    ``enabled`` is False (``emit`` then prints through click as usual)."""

    def __init__(self, enabled: bool = True) -> None:
        self.enabled = enabled
        self._real: Any = None
        self._fd: int | None = None
        self._saved: int | None = None
        self._stream: IO[str] | None = None

    def __enter__(self) -> JsonOutput:
        if not self.enabled:
            return self
        self._real = sys.stdout
        with contextlib.suppress(Exception):
            self._real.flush()
        try:
            fd = self._real.fileno()
        except (AttributeError, OSError, ValueError):  # not a real file (click's test runner)
            fd = None
        if fd is not None:
            try:
                err = sys.stderr.fileno()
            except (AttributeError, OSError, ValueError):
                err = 2
            _flush_c_stdio()
            self._fd, self._saved = fd, os.dup(fd)
            os.dup2(err, fd)
            self._stream = open(self._saved, "w", encoding="utf-8", closefd=False)  # noqa: SIM115
        else:
            self._stream = self._real
        sys.stdout = sys.stderr
        return self

    def emit(self, doc: Any, indent: int | None = None, default: Callable[[Any], Any] | None = None) -> None:
        """Print ``doc`` as one JSON line (``indent``: pretty-printed) on the real stdout."""
        text = json.dumps(doc, indent=indent, default=default)
        if self._stream is None:
            click.echo(text)
            return
        self._stream.write(text + "\n")
        self._stream.flush()

    def __exit__(self, *_: Any) -> None:
        if not self.enabled or self._real is None:
            return
        with contextlib.suppress(Exception):
            sys.stdout.flush()
        _flush_c_stdio()
        sys.stdout = self._real
        if self._saved is not None and self._fd is not None:
            assert self._stream is not None
            self._stream.close()
            os.dup2(self._saved, self._fd)
            os.close(self._saved)
        self._stream, self._saved, self._fd, self._real = None, None, None, None

