"""Shaded previews (for ``mocagen preview``): Lambert shading with a head light, in the
same GL context as the IUV pass, 2x supersampled. Not ground truth.

    rgb = render_shaded(vertices, faces, frame_camera, 224)   # (224, 224, 3) uint8
"""

from __future__ import annotations

import ctypes
import os
from typing import Any

import cv2
import numpy as np

from mocagen.errors import RenderError

_VERTEX = """#version 330 core
layout(location = 0) in vec3 position;
layout(location = 1) in vec3 normal;
uniform mat3 R;
uniform vec3 t;
uniform mat4 P;
out vec3 n_cam;
out vec3 p_cam;
void main() {
    p_cam = R * position + t;
    n_cam = R * normal;
    gl_Position = P * vec4(p_cam, 1.0);
}
"""

_FRAGMENT = """#version 330 core
in vec3 n_cam;
in vec3 p_cam;
uniform vec3 albedo;
layout(location = 0) out vec4 color;
void main() {
    vec3 n = normalize(n_cam);
    vec3 to_eye = normalize(-p_cam);
    float lambert = abs(dot(n, to_eye));
    color = vec4(albedo * (0.25 + 0.75 * lambert), 1.0);
}
"""

SUPERSAMPLE = 2
_CACHE: dict[tuple[int, int, int], _Shader] = {}  # (pid, width, height): GL objects live in one process


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(V, 3) float32 area-weighted unit vertex normals of a CCW mesh."""
    v = np.asarray(vertices, np.float64)
    tri = v[faces]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n = np.zeros_like(v)
    for k in range(3):
        np.add.at(n, faces[:, k], fn)
    return (n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)).astype(np.float32)


class _Shader:
    def __init__(self, width: int, height: int) -> None:
        from OpenGL import GL

        from mocagen.render.gl import compile_program, create_framebuffer
        from mocagen.render.platforms import get_context

        self.context = get_context()
        self.width, self.height = width, height
        self.program = compile_program({"vertex": _VERTEX, "fragment": _FRAGMENT})
        self.fbo, _ = create_framebuffer(width, height, ["rgba8"])
        self.vao = GL.glGenVertexArrays(1)
        self.vbo, self.ebo = (int(b) for b in GL.glGenBuffers(2))
        self.uniforms = {n: GL.glGetUniformLocation(self.program, n) for n in ("R", "t", "P", "albedo")}
        self.rgba = np.empty((height, width, 4), np.uint8)

    def draw(self, vertices: np.ndarray, faces: np.ndarray, K: np.ndarray, R: np.ndarray, t: np.ndarray,
             projection: str, albedo: tuple[float, float, float], background: tuple[int, int, int]) -> np.ndarray:  # fmt: skip
        from OpenGL import GL

        from mocagen.render import iuv
        from mocagen.render.gl import projection_matrix, read_attachment

        iuv._BOUND[0] = None  # the IUV renderers must re-bind their state after this
        self.context.make_current()
        data = np.ascontiguousarray(np.concatenate([vertices, vertex_normals(vertices, faces)], axis=1), np.float32)
        idx = np.ascontiguousarray(faces, np.uint32)
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self.fbo)
        GL.glDrawBuffers(1, [GL.GL_COLOR_ATTACHMENT0])
        GL.glViewport(0, 0, self.width, self.height)
        GL.glEnable(GL.GL_DEPTH_TEST)
        GL.glDisable(GL.GL_CULL_FACE)
        GL.glUseProgram(self.program)
        GL.glBindVertexArray(self.vao)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, self.vbo)
        GL.glBufferData(GL.GL_ARRAY_BUFFER, data.nbytes, ctypes.c_void_p(data.ctypes.data), GL.GL_STREAM_DRAW)
        GL.glVertexAttribPointer(0, 3, GL.GL_FLOAT, GL.GL_FALSE, 24, ctypes.c_void_p(0))
        GL.glVertexAttribPointer(1, 3, GL.GL_FLOAT, GL.GL_FALSE, 24, ctypes.c_void_p(12))
        GL.glEnableVertexAttribArray(0)
        GL.glEnableVertexAttribArray(1)
        GL.glBindBuffer(GL.GL_ELEMENT_ARRAY_BUFFER, self.ebo)
        GL.glBufferData(GL.GL_ELEMENT_ARRAY_BUFFER, idx.nbytes, ctypes.c_void_p(idx.ctypes.data), GL.GL_STREAM_DRAW)
        P = projection_matrix(K, self.width, self.height, 0.05, 1000.0, projection)
        GL.glUniformMatrix3fv(self.uniforms["R"], 1, GL.GL_TRUE, np.asarray(R, np.float32))
        GL.glUniform3fv(self.uniforms["t"], 1, np.asarray(t, np.float32).reshape(3))
        GL.glUniformMatrix4fv(self.uniforms["P"], 1, GL.GL_TRUE, P)
        GL.glUniform3fv(self.uniforms["albedo"], 1, np.asarray(albedo, np.float32))
        GL.glClearBufferfv(GL.GL_COLOR, 0, np.array([*background, 255], np.float32) / 255.0)
        GL.glClearBufferfv(GL.GL_DEPTH, 0, np.ones(1, np.float32))
        GL.glDrawElements(GL.GL_TRIANGLES, idx.size, GL.GL_UNSIGNED_INT, None)
        GL.glBindVertexArray(0)
        read_attachment(0, "rgba8", self.rgba)
        return cv2.cvtColor(self.rgba, cv2.COLOR_RGBA2RGB)


def render_shaded(
    vertices: np.ndarray, faces: np.ndarray, camera: Any, size: int | tuple[int, int] = 224,
    albedo: tuple[float, float, float] = (0.72, 0.76, 0.86), background: tuple[int, int, int] = (0, 0, 0),
) -> np.ndarray:  # fmt: skip
    """Shaded preview of a mesh.

    Args:
        vertices: (V, 3) world positions; faces: (F, 3) int.
        camera: anything with K (3, 3), R (3, 3), t (3,) and optionally ``projection``
            (e.g. a FrameCamera), or a tuple (K, R, t). K is for an image of ``size``.
        size: side of a square image or (width, height).
    Returns:
        (H, W, 3) uint8 RGB.
    """
    if isinstance(camera, tuple):
        K, R, t = camera
        projection = "perspective"
    else:
        K, R, t, projection = camera.K, camera.R, camera.t, getattr(camera, "projection", "perspective")
    width, height = (size, size) if isinstance(size, int) else (int(size[0]), int(size[1]))
    if not (0 < width <= 4096 and 0 < height <= 4096):
        raise RenderError(f"render_shaded: expected 1..4096 px per side, found {width}x{height}")
    s = SUPERSAMPLE
    key = (os.getpid(), width * s, height * s)
    if key not in _CACHE:
        _CACHE[key] = _Shader(key[1], key[2])
    # Scale K to the supersampled image: pixel edges stay at edges.
    A = np.array([[s, 0, (s - 1) / 2], [0, s, (s - 1) / 2], [0, 0, 1.0]])
    big = _CACHE[key].draw(np.asarray(vertices, np.float32), np.asarray(faces), A @ np.asarray(K, np.float64),
                           R, t, projection, albedo, background)  # fmt: skip
    return cv2.resize(big, (width, height), interpolation=cv2.INTER_AREA)
