"""Small OpenGL 3.3 core helpers: shader programs, framebuffers, projection matrices.

Import only after a context exists (mocagen.render.platforms.get_context), since
PyOpenGL binds its platform at first import.
"""

from __future__ import annotations

import ctypes

import numpy as np

from mocagen.errors import RenderError


def compile_program(sources: dict[str, str]) -> int:
    """Link a program from {"vertex"|"geometry"|"fragment": GLSL source}."""
    from OpenGL import GL

    kinds = {"vertex": GL.GL_VERTEX_SHADER, "geometry": GL.GL_GEOMETRY_SHADER, "fragment": GL.GL_FRAGMENT_SHADER}
    program = GL.glCreateProgram()
    shaders = []
    for kind, src in sources.items():
        sh = GL.glCreateShader(kinds[kind])
        GL.glShaderSource(sh, src)
        GL.glCompileShader(sh)
        if not GL.glGetShaderiv(sh, GL.GL_COMPILE_STATUS):
            log = GL.glGetShaderInfoLog(sh).decode(errors="replace")
            raise RenderError(f"{kind} shader: compile failed: {log.strip()}")
        GL.glAttachShader(program, sh)
        shaders.append(sh)
    GL.glLinkProgram(program)
    if not GL.glGetProgramiv(program, GL.GL_LINK_STATUS):
        raise RenderError(f"shader program: link failed: {GL.glGetProgramInfoLog(program).decode(errors='replace').strip()}")
    for sh in shaders:
        GL.glDetachShader(program, sh)
        GL.glDeleteShader(sh)
    return int(program)


# attachment name -> (internal format, read format, read type, numpy dtype, components)
def attachment_formats() -> dict[str, tuple[int, int, int, type, int]]:
    from OpenGL import GL

    return {
        "rgba8": (GL.GL_RGBA8, GL.GL_RGBA, GL.GL_UNSIGNED_BYTE, np.uint8, 4),
        "r32f": (GL.GL_R32F, GL.GL_RED, GL.GL_FLOAT, np.float32, 1),
        "r32i": (GL.GL_R32I, GL.GL_RED_INTEGER, GL.GL_INT, np.int32, 1),
        "rgba32f": (GL.GL_RGBA32F, GL.GL_RGBA, GL.GL_FLOAT, np.float32, 4),
    }


def create_framebuffer(width: int, height: int, colors: list[str]) -> tuple[int, list[int]]:
    """FBO with one single-sampled renderbuffer per entry of ``colors`` (keys of
    attachment_formats) plus a 32-bit float depth buffer. Returns (fbo, renderbuffers)."""
    from OpenGL import GL

    fmts = attachment_formats()
    fbo = GL.glGenFramebuffers(1)
    GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, fbo)
    rbs = []
    for i, name in enumerate(colors + ["depth"]):
        rb = GL.glGenRenderbuffers(1)
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, rb)
        internal = GL.GL_DEPTH_COMPONENT32F if name == "depth" else fmts[name][0]
        GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, internal, width, height)
        point = GL.GL_DEPTH_ATTACHMENT if name == "depth" else GL.GL_COLOR_ATTACHMENT0 + i
        GL.glFramebufferRenderbuffer(GL.GL_FRAMEBUFFER, point, GL.GL_RENDERBUFFER, rb)
        rbs.append(int(rb))
    status = GL.glCheckFramebufferStatus(GL.GL_FRAMEBUFFER)
    if status != GL.GL_FRAMEBUFFER_COMPLETE:
        raise RenderError(f"framebuffer {width}x{height} {colors}: incomplete (status 0x{int(status):04X})")
    return int(fbo), rbs


def read_attachment(index: int, fmt: str, out: np.ndarray) -> np.ndarray:
    """glReadPixels of color attachment ``index`` into the preallocated ``out`` (H, W[, C])."""
    from OpenGL import GL
    from OpenGL.raw.GL.VERSION.GL_1_0 import glReadPixels

    _, read_format, read_type, _, _ = attachment_formats()[fmt]
    GL.glReadBuffer(GL.GL_COLOR_ATTACHMENT0 + index)
    glReadPixels(0, 0, out.shape[1], out.shape[0], read_format, read_type, ctypes.c_void_p(out.ctypes.data))
    return out


def projection_matrix(K: np.ndarray, width: int, height: int, near: float, far: float, projection: str) -> np.ndarray:
    """(4, 4) float32 clip-from-camera matrix for an OpenCV camera (x right, y down, z forward).

    Pixel centre (u, v) = (j, i) of the image lands on GL window pixel (j, i), so GL row 0
    is image row 0 and glReadPixels returns the image top row first (no flip needed).
    """
    fx, fy, cx, cy, skew = K[0, 0], K[1, 1], K[0, 2], K[1, 2], K[0, 1]
    P = np.zeros((4, 4))
    P[0, 0], P[0, 1], P[1, 1] = 2 * fx / width, 2 * skew / width, 2 * fy / height
    ox, oy = 2 * (cx + 0.5) / width - 1, 2 * (cy + 0.5) / height - 1
    if projection == "orthographic":
        P[0, 3], P[1, 3] = ox, oy
        P[2, 2], P[2, 3] = 2 / (far - near), -(far + near) / (far - near)
        P[3, 3] = 1.0
    else:
        P[0, 2], P[1, 2] = ox, oy
        P[2, 2], P[2, 3] = (far + near) / (far - near), -2 * far * near / (far - near)
        P[3, 2] = 1.0
    return P.astype(np.float32)
