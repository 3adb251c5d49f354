"""OSMesa: Mesa's off-screen software context (Debian: libosmesa6).

The context is made current on a 1x1 client buffer; everything is drawn into FBOs.
"""

from __future__ import annotations

import ctypes

from mocagen.render.platforms.base import Platform, PlatformError, load_library

OSMESA_RGBA = 0x1908
OSMESA_FORMAT = 0x22
OSMESA_DEPTH_BITS = 0x30
OSMESA_STENCIL_BITS = 0x31
OSMESA_ACCUM_BITS = 0x32
OSMESA_PROFILE = 0x33
OSMESA_CORE_PROFILE = 0x34
OSMESA_CONTEXT_MAJOR_VERSION = 0x36
OSMESA_CONTEXT_MINOR_VERSION = 0x37
GL_UNSIGNED_BYTE = 0x1401


class OSMesaPlatform(Platform):
    name = "osmesa"
    pyopengl_platform = "osmesa"
    packages = "libosmesa6 (Debian/Ubuntu: apt-get install -y libosmesa6) and PyOpenGL>=3.1.10"

    def __init__(self) -> None:
        super().__init__()
        self._lib: ctypes.CDLL | None = None
        self._context: int | None = None
        self._buffer = (ctypes.c_uint8 * 4)()

    def _create(self) -> None:
        lib = self._lib = load_library(["libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so"], "OSMesa", self.packages)
        create = getattr(lib, "OSMesaCreateContextAttribs", None)
        if create is None:
            raise PlatformError("this libOSMesa has no OSMesaCreateContextAttribs (Mesa < 12); upgrade libosmesa6")
        create.restype, create.argtypes = ctypes.c_void_p, [ctypes.POINTER(ctypes.c_int), ctypes.c_void_p]
        lib.OSMesaMakeCurrent.restype = ctypes.c_ubyte
        lib.OSMesaMakeCurrent.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_uint, ctypes.c_int, ctypes.c_int]
        lib.OSMesaDestroyContext.argtypes = [ctypes.c_void_p]
        values = [
            OSMESA_FORMAT, OSMESA_RGBA, OSMESA_DEPTH_BITS, 24, OSMESA_STENCIL_BITS, 0, OSMESA_ACCUM_BITS, 0,
            OSMESA_PROFILE, OSMESA_CORE_PROFILE, OSMESA_CONTEXT_MAJOR_VERSION, 3,
            OSMESA_CONTEXT_MINOR_VERSION, 3, 0,
        ]  # fmt: skip
        ctx = create((ctypes.c_int * len(values))(*values), None)
        if not ctx:
            raise PlatformError("OSMesaCreateContextAttribs(3.3 core) returned NULL")
        self._context = ctx
        self.detail = "OSMesa"
        self.make_current()

    def make_current(self) -> None:
        assert self._lib is not None  # internal invariant: create() ran
        if not self._lib.OSMesaMakeCurrent(self._context, self._buffer, GL_UNSIGNED_BYTE, 1, 1):
            raise PlatformError("OSMesaMakeCurrent failed")

    def _destroy(self) -> None:
        if self._lib is not None and self._context:
            self._lib.OSMesaDestroyContext(self._context)
        self._context = None
