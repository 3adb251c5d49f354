"""EGL without a display: device enumeration, then Mesa's surfaceless platform.

``eglGetDisplay(EGL_DEFAULT_DISPLAY)`` is tried last: on Mesa it picks X11 and fails
(EGL_BAD_ALLOC) on a headless machine. On a machine with several EGL devices the
first one may be a software rasterizer: hardware devices (with a DRM device file or
CUDA) come first; ``MOCAGEN_EGL_DEVICE=N`` picks device N of eglQueryDevicesEXT.
"""

from __future__ import annotations

import ctypes
import os
from typing import Any

from mocagen.render.platforms.base import Platform, PlatformError, load_library

EGL_NO_DISPLAY = None
EGL_DEFAULT_DISPLAY = None
EGL_EXTENSIONS = 0x3055
EGL_VENDOR = 0x3053
EGL_NONE = 0x3038
EGL_SURFACE_TYPE = 0x3033
EGL_PBUFFER_BIT = 0x0001
EGL_RENDERABLE_TYPE = 0x3040
EGL_OPENGL_BIT = 0x0008
EGL_OPENGL_API = 0x30A2
EGL_CONTEXT_MAJOR_VERSION = 0x3098
EGL_CONTEXT_MINOR_VERSION = 0x30FB
EGL_CONTEXT_OPENGL_PROFILE_MASK = 0x30FD
EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT = 0x1
EGL_PLATFORM_DEVICE_EXT = 0x313F
EGL_PLATFORM_SURFACELESS_MESA = 0x31DD
EGL_DRM_DEVICE_FILE_EXT = 0x3233

_vp = ctypes.c_void_p
_int = ctypes.c_int32


class _EGL:
    """The few EGL entry points we need, typed."""

    def __init__(self) -> None:
        lib = load_library(["libEGL.so.1", "libEGL.so"], "EGL", EGLPlatform.packages)
        self.lib = lib
        for name, res, args in [
            ("eglGetProcAddress", _vp, [ctypes.c_char_p]),
            ("eglQueryString", ctypes.c_char_p, [_vp, _int]),
            ("eglGetDisplay", _vp, [_vp]),
            ("eglInitialize", ctypes.c_uint, [_vp, ctypes.POINTER(_int), ctypes.POINTER(_int)]),
            ("eglTerminate", ctypes.c_uint, [_vp]),
            ("eglBindAPI", ctypes.c_uint, [ctypes.c_uint]),
            ("eglChooseConfig", ctypes.c_uint, [_vp, ctypes.POINTER(_int), ctypes.POINTER(_vp), _int, ctypes.POINTER(_int)]),
            ("eglCreateContext", _vp, [_vp, _vp, _vp, ctypes.POINTER(_int)]),
            ("eglDestroyContext", ctypes.c_uint, [_vp, _vp]),
            ("eglMakeCurrent", ctypes.c_uint, [_vp, _vp, _vp, _vp]),
            ("eglGetError", _int, []),
        ]:
            fn = getattr(lib, name)  # ctypes caches it: later lookups get these types
            fn.restype, fn.argtypes = res, args

    def __getattr__(self, name: str) -> Any:
        return getattr(self.lib, name)

    def ext(self, name: str, res: Any, args: list) -> Any:
        addr = self.eglGetProcAddress(name.encode())
        return ctypes.CFUNCTYPE(res, *args)(addr) if addr else None

    def error(self) -> str:
        return f"0x{self.eglGetError() & 0xFFFF:04X}"


def _attribs(*values: int) -> ctypes.Array:
    return (_int * (len(values) + 1))(*values, EGL_NONE)


class EGLPlatform(Platform):
    name = "egl"
    pyopengl_platform = "egl"
    packages = "libegl1 libegl-mesa0 libgl1-mesa-dri (Debian/Ubuntu: apt-get install -y libegl1 libegl-mesa0 libgl1-mesa-dri)"

    def __init__(self) -> None:
        super().__init__()
        self._egl: _EGL | None = None
        self._display: int | None = None
        self._context: int | None = None

    def _displays(self, egl: _EGL) -> list[tuple[str, Any]]:
        """Candidate (description, display) pairs, best first."""
        out: list[tuple[str, Any]] = []
        client = (egl.eglQueryString(EGL_NO_DISPLAY, EGL_EXTENSIONS) or b"").decode()
        get_platform_display = egl.ext("eglGetPlatformDisplayEXT", _vp, [ctypes.c_uint, _vp, ctypes.POINTER(_int)])
        query_devices = egl.ext("eglQueryDevicesEXT", ctypes.c_uint, [_int, ctypes.POINTER(_vp), ctypes.POINTER(_int)])
        query_string = egl.ext("eglQueryDeviceStringEXT", ctypes.c_char_p, [_vp, _int])
        wanted = os.environ.get("MOCAGEN_EGL_DEVICE", "").strip()
        if get_platform_display and query_devices and "EGL_EXT_platform_device" in client:
            devices = (_vp * 16)()
            n = _int(0)
            query_devices(16, devices, ctypes.byref(n))
            ranked = []
            for i in range(n.value):
                exts = (query_string(devices[i], EGL_EXTENSIONS) or b"").decode() if query_string else ""
                hardware = "EGL_MESA_device_software" not in exts and ("drm" in exts.lower() or "cuda" in exts.lower())
                ranked.append((0 if hardware else 1, i, exts))
            if wanted:
                if not wanted.isdigit() or int(wanted) >= n.value:
                    raise PlatformError(f"MOCAGEN_EGL_DEVICE={wanted!r}: expected an index in 0..{n.value - 1}")
                ranked = [r for r in ranked if r[1] == int(wanted)]
            for _, i, exts in sorted(ranked):
                out.append((f"device {i} ({exts or 'no extensions'})", get_platform_display(EGL_PLATFORM_DEVICE_EXT, devices[i], None)))
        if not wanted and get_platform_display and "EGL_MESA_platform_surfaceless" in client:
            out.append(("Mesa surfaceless", get_platform_display(EGL_PLATFORM_SURFACELESS_MESA, None, None)))
        if not wanted:
            out.append(("default display", egl.eglGetDisplay(EGL_DEFAULT_DISPLAY)))
        return out

    def _create(self) -> None:
        egl = self._egl = _EGL()
        failures = []
        for desc, display in self._displays(egl):
            if not display:
                failures.append(f"{desc}: no display ({egl.error()})")
                continue
            try:
                self._context = self._context_on(egl, display)
            except PlatformError as exc:
                failures.append(f"{desc}: {exc}")
                egl.eglTerminate(display)
                continue
            self._display, self.detail = display, desc
            return
        raise PlatformError("; ".join(failures) or "no EGL display found")

    def _context_on(self, egl: _EGL, display: int) -> int:
        major, minor = _int(), _int()
        if not egl.eglInitialize(display, ctypes.byref(major), ctypes.byref(minor)):
            raise PlatformError(f"eglInitialize failed ({egl.error()})")
        if not egl.eglBindAPI(EGL_OPENGL_API):
            raise PlatformError(f"eglBindAPI(OpenGL) failed ({egl.error()})")
        config, n = _vp(), _int(0)
        for attrs in (_attribs(EGL_SURFACE_TYPE, EGL_PBUFFER_BIT, EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT),
                      _attribs(EGL_SURFACE_TYPE, 0, EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT)):  # fmt: skip
            if egl.eglChooseConfig(display, attrs, ctypes.byref(config), 1, ctypes.byref(n)) and n.value:
                break
        else:
            raise PlatformError(f"no OpenGL-renderable EGL config ({egl.error()})")
        ctx_attrs = _attribs(
            EGL_CONTEXT_MAJOR_VERSION, 3, EGL_CONTEXT_MINOR_VERSION, 3,
            EGL_CONTEXT_OPENGL_PROFILE_MASK, EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT,
        )  # fmt: skip
        ctx = egl.eglCreateContext(display, config, None, ctx_attrs)
        if not ctx:
            raise PlatformError(f"eglCreateContext(3.3 core) failed ({egl.error()})")
        if not egl.eglMakeCurrent(display, None, None, ctx):
            egl.eglDestroyContext(display, ctx)
            raise PlatformError(f"eglMakeCurrent without surface failed ({egl.error()})")
        return int(ctx)

    def make_current(self) -> None:
        assert self._egl is not None  # internal invariant: create() ran
        if not self._egl.eglMakeCurrent(self._display, None, None, self._context):
            raise PlatformError(f"eglMakeCurrent failed ({self._egl.error()})")

    def _destroy(self) -> None:
        if self._egl is not None and self._display:
            self._egl.eglMakeCurrent(self._display, None, None, None)
            if self._context:
                self._egl.eglDestroyContext(self._display, self._context)
            self._egl.eglTerminate(self._display)
        self._display = self._context = None
