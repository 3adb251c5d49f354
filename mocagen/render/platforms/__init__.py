"""Off-screen GL platforms: EGL and OSMesa behind one interface (base.Platform).

``get_context()`` returns the process's one context, creating it on first use:
``MOCAGEN_GL=egl|osmesa`` forces a platform, otherwise EGL is tried first, then
OSMesa. When none works a RenderError lists each platform tried, what failed and
what to install. Creating the context also tunes malloc (see base.tune_malloc).
"""

from __future__ import annotations

import importlib
import os

from mocagen.errors import RenderError
from mocagen.render.platforms.base import Platform, PlatformError, tune_malloc

# MOCAGEN_GL value -> (module, class); the order is the automatic order.
PLATFORMS: dict[str, tuple[str, str]] = {
    "egl": ("mocagen.render.platforms.egl", "EGLPlatform"),
    "osmesa": ("mocagen.render.platforms.osmesa", "OSMesaPlatform"),
}

_CONTEXT: tuple[int, Platform] | None = None


def platform_names() -> list[str]:
    """Platforms to try, in order, from ``MOCAGEN_GL`` (unset or 'auto': all)."""
    choice = os.environ.get("MOCAGEN_GL", "").strip().lower()
    if choice in ("", "auto"):
        return list(PLATFORMS)
    if choice not in PLATFORMS:
        raise RenderError(f"MOCAGEN_GL={choice!r}: expected one of {sorted(PLATFORMS)} or 'auto'")
    return [choice]


def create_platform(names: list[str] | None = None) -> Platform:
    """Create a context on the first platform of ``names`` that works (not cached)."""
    names = platform_names() if names is None else names
    failures = []
    for name in names:
        module, cls = PLATFORMS[name]
        platform: Platform = getattr(importlib.import_module(module), cls)()
        try:
            platform.create()
        except PlatformError as exc:
            failures.append(f"{name}: {exc} [install: {platform.packages}]")
            continue
        return platform
    raise RenderError("no off-screen OpenGL 3.3 context could be created; tried " + " | ".join(failures))


def prepare_worker(workers_per_machine: int) -> None:
    """Call at the start of a render worker process, before its first frame.

    Tunes malloc (see base.tune_malloc) and, when fewer than two cores are left beside
    the workers and ``LP_NUM_THREADS`` is unset, sets it to 0 so llvmpipe rasterizes in
    the calling thread: its helper threads then only compete with the workers (measured
    on 2 cores, 224 px: one process 375 frames/s with LP_NUM_THREADS=0 against 220 with
    llvmpipe's threads). No effect on a context that already exists.
    """
    tune_malloc()
    if (os.cpu_count() or 1) - workers_per_machine < 2:
        os.environ.setdefault("LP_NUM_THREADS", "0")


def get_context() -> Platform:
    """The process's GL context (created once per process; a forked child makes its own)."""
    global _CONTEXT
    pid = os.getpid()
    if _CONTEXT is None or _CONTEXT[0] != pid:
        tune_malloc()
        _CONTEXT = (pid, create_platform())
    else:
        _CONTEXT[1].make_current()
    return _CONTEXT[1]


__all__ = ["PLATFORMS", "Platform", "PlatformError", "create_platform", "get_context", "platform_names", "prepare_worker"]
