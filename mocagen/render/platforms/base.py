"""The interface every off-screen GL platform implements.

A platform creates ONE OpenGL 3.3 core context for the process and makes it current;
all rendering goes to framebuffer objects, so no window or pbuffer surface is needed.
Context creation talks to the platform library through ctypes, *before* PyOpenGL is
imported, so a platform that fails leaves PyOpenGL free to bind another one
(PyOpenGL fixes its platform from ``PYOPENGL_PLATFORM`` at first import).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys
from abc import ABC, abstractmethod
from typing import Any

from mocagen.errors import RenderError


class PlatformError(RenderError):
    """One platform could not create a context (collected into the final RenderError)."""


class Platform(ABC):
    """One off-screen GL context for this process.

    Subclasses set ``name`` (the ``MOCAGEN_GL`` value), ``pyopengl_platform`` (the
    ``PYOPENGL_PLATFORM`` value), ``packages`` (what to install when it fails) and
    implement ``_create`` / ``make_current`` / ``_destroy``.
    """

    name: str = ""
    pyopengl_platform: str = ""
    packages: str = ""

    def __init__(self) -> None:
        self.created = False
        self.detail = ""  # which display / device was used

    def create(self) -> None:
        """Create the context, make it current and bind PyOpenGL to this platform.

        Raises PlatformError saying what failed.
        """
        self._check_pyopengl()
        self._create()
        os.environ["PYOPENGL_PLATFORM"] = self.pyopengl_platform
        self.created = True

    def _check_pyopengl(self) -> None:
        if "OpenGL.platform" not in sys.modules:
            return
        bound = os.environ.get("PYOPENGL_PLATFORM", "")
        if bound != self.pyopengl_platform:
            raise PlatformError(
                f"PyOpenGL was already imported in this process for platform {bound or '(default)'!r}; "
                f"set MOCAGEN_GL / PYOPENGL_PLATFORM before anything imports OpenGL (e.g. pyrender)"
            )

    @abstractmethod
    def _create(self) -> None: ...

    @abstractmethod
    def make_current(self) -> None: ...

    @abstractmethod
    def _destroy(self) -> None: ...

    def delete(self) -> None:
        if self.created:
            self._destroy()
            self.created = False

    def info(self) -> dict[str, Any]:
        """Platform, vendor, renderer and GL version strings of the current context."""
        from OpenGL import GL

        def s(e: int) -> str:
            v = GL.glGetString(e)
            return v.decode() if isinstance(v, bytes) else str(v)

        return {
            "platform": self.name, "detail": self.detail, "vendor": s(GL.GL_VENDOR),
            "renderer": s(GL.GL_RENDERER), "version": s(GL.GL_VERSION),
        }  # fmt: skip


def load_library(names: list[str], what: str, packages: str) -> ctypes.CDLL:
    """dlopen the first loadable of ``names`` (sonames), or raise PlatformError."""
    errors = []
    for n in names:
        try:
            return ctypes.CDLL(n, mode=ctypes.RTLD_GLOBAL)
        except OSError as exc:
            errors.append(str(exc))
    found = ctypes.util.find_library(names[0].split(".so")[0].removeprefix("lib"))
    raise PlatformError(f"{what}: cannot load {names} ({'; '.join(errors)}; find_library: {found}); install {packages}")


def tune_malloc() -> bool:
    """Stop glibc from trimming the heap after every frame (llvmpipe allocates per frame:
    trimming costs ~38% of a frame here). Returns False where mallopt is unavailable."""
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:
        return False
    M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
    ok = libc.mallopt(M_TRIM_THRESHOLD, 256 << 20) == 1
    return bool(ok and libc.mallopt(M_MMAP_THRESHOLD, 32 << 20) == 1)
