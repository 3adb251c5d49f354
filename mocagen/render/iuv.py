"""The IUV pass: DensePose part index and surface coordinates per pixel, exactly.

OpenGL 3.3 core, own shaders, a single-sampled FBO (no MSAA: a blended pixel would
carry a part index no face has), depth test, back faces culled. The part index goes
through a ``flat`` integer varying and is written as ``I / 255`` into an 8-bit
normalized target, which stores exactly ``I``. U and V are perspective-correct and
stored as ``round(U * 255)``. Pixel (i, j) is shaded at its centre (u, v) = (j, i).

Per frame only positions are uploaded; the camera (K, R, t) is a uniform.

    renderer = IUVRenderer(template, 224, 224, channels=("iuv", "depth"))
    frame = renderer.render(vertices, K, R, t)   # -> RenderedFrame
"""

from __future__ import annotations

import ctypes
import os
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from mocagen.errors import RenderError
from mocagen.render.mesh import RenderMesh, as_render_mesh
from mocagen.shards.channels import IMAGE_CHANNELS, RENDER_OUTPUTS, RenderOutput, depth_to_mm

# The render outputs (mocagen.shards.channels) plus "depth_mm": depth as stored in shards.
DEPTH_MM = "depth_mm"
CHANNELS = (*RENDER_OUTPUTS, DEPTH_MM)
_DEPTH = IMAGE_CHANNELS["depth"]
_DEPTH_MM_OUTPUT = RenderOutput(DEPTH_MM, _DEPTH.dtype, _DEPTH.shape, _DEPTH.units)
# The renderer whose GL state is bound in this process (anything else that draws resets it).
_BOUND: list[object | None] = [None]
DEFAULT_NEAR_M, DEFAULT_FAR_M = 0.05, 1000.0

_VERTEX = """#version 330 core
layout(location = 0) in vec3 position;
layout(location = 1) in vec2 uv;
layout(location = 2) in uint part;
uniform mat3 R;
uniform vec3 t;
uniform mat4 P;
flat out uint {p}part_v;
out vec2 {p}uv_v;
out float {p}z_v;
void main() {{
    vec3 c = R * position + t;
    {p}part_v = part;
    {p}uv_v = uv;
    {p}z_v = c.z;
    gl_Position = P * vec4(c, 1.0);
}}
"""

# Adds exact face ids (gl_PrimitiveIDIn = render face index, mapped to template faces on
# readback through RenderMesh.face_order) and barycentrics.
_GEOMETRY = """#version 330 core
layout(triangles) in;
layout(triangle_strip, max_vertices = 3) out;
flat in uint g_part_v[];
in vec2 g_uv_v[];
in float g_z_v[];
flat out uint part_v;
out vec2 uv_v;
out float z_v;
out vec3 bary_v;
flat out int face_v;
void main() {
    for (int k = 0; k < 3; ++k) {
        gl_Position = gl_in[k].gl_Position;
        part_v = g_part_v[k];
        uv_v = g_uv_v[k];
        z_v = g_z_v[k];
        bary_v = vec3(k == 0, k == 1, k == 2);
        face_v = gl_PrimitiveIDIn;
        EmitVertex();
    }
    EndPrimitive();
}
"""

_FRAGMENT = """#version 330 core
flat in uint part_v;
in vec2 uv_v;
in float z_v;
{extra_in}
layout(location = 0) out vec4 iuv;
layout(location = 1) out float depth;
{extra_out}
void main() {{
    iuv = vec4(float(part_v) / 255.0, uv_v, 0.0);
    depth = z_v;
    {extra_main}
}}
"""


def _sources(exact: bool) -> dict[str, str]:
    if not exact:
        return {"vertex": _VERTEX.format(p=""), "fragment": _FRAGMENT.format(extra_in="", extra_out="", extra_main="")}
    frag = _FRAGMENT.format(
        extra_in="in vec3 bary_v;\nflat in int face_v;",
        extra_out="layout(location = 2) out int face;\nlayout(location = 3) out vec4 bary;",
        extra_main="face = face_v;\n    bary = vec4(bary_v, 0.0);",
    )
    return {"vertex": _VERTEX.format(p="g_"), "geometry": _GEOMETRY, "fragment": frag}


@dataclass
class RenderedFrame:
    """One rendered frame; absent channels are None.

    Attributes:
        iuv: (H, W, 3) uint8 (I, round(U*255), round(V*255)); I = 0 and U = V = 0 on background.
        depth: (H, W) float32 camera z in metres, 0 on background.
        depth_mm: (H, W) uint16 camera z in millimetres (rounded, clipped at 65535), 0 on background.
        face_id: (H, W) int32 template face index, -1 on background.
        barycentric: (H, W, 3) float32 perspective-correct weights of the face's corners
            (template ``faces[face_id]`` order); the surface point is
            ``sum_k barycentric[..., k] * vertices[faces[face_id, k]]``. 0 on background.
    """

    iuv: np.ndarray | None = None
    depth: np.ndarray | None = None
    depth_mm: np.ndarray | None = None
    face_id: np.ndarray | None = None
    barycentric: np.ndarray | None = None


def gl_strings() -> dict[str, str]:
    """GL_VENDOR, GL_RENDERER and GL_VERSION of the current context, as the shard
    attributes ``gl_vendor``, ``gl_renderer``, ``gl_version`` (mocagen.shards.schema)."""
    from OpenGL import GL

    def get(name: int) -> str:
        raw = GL.glGetString(name) or b""
        return raw.decode("utf-8", "replace") if isinstance(raw, bytes) else str(raw)

    return {"gl_vendor": get(GL.GL_VENDOR), "gl_renderer": get(GL.GL_RENDERER), "gl_version": get(GL.GL_VERSION)}


class IUVRenderer:
    """Rasterizes one template at one size in this process's GL context.

    Args:
        mesh: a Template, a RenderMesh, or anything with faces / face_parts / corner_uv.
        width, height: output size in pixels.
        channels: subset of CHANNELS to produce ("face_id" or "barycentric" switch on a
            geometry-shader program; "depth_mm" implies reading depth).
        cull: cull back faces (right for closed meshes; turn off for open ones).
        near, far: clip distances in metres.

    ``gl_strings``: GL vendor / renderer / version of the context it draws in (gl_strings()).
    """

    def __init__(
        self, mesh: Any, width: int, height: int, channels: tuple[str, ...] = ("iuv", "depth"),
        cull: bool = True, near: float = DEFAULT_NEAR_M, far: float = DEFAULT_FAR_M,
    ) -> None:  # fmt: skip
        from mocagen.render.platforms import get_context

        unknown = sorted(set(channels) - set(CHANNELS))
        if unknown:
            raise RenderError(f"IUVRenderer: unknown channels {unknown}; expected a subset of {CHANNELS}")
        if not (0 < width <= 8192 and 0 < height <= 8192):
            raise RenderError(f"IUVRenderer: expected 1..8192 px per side, found {width}x{height}")
        self.context = get_context()
        self.mesh: RenderMesh = as_render_mesh(mesh)
        self.width, self.height = int(width), int(height)
        self.channels = tuple(channels)
        self.exact = "face_id" in channels or "barycentric" in channels
        self.want_depth = "depth" in channels or "depth_mm" in channels
        self.cull, self.near, self.far = cull, float(near), float(far)
        self._positions = np.empty((self.mesh.num_vertices, 3), np.float32)
        self._face_order = self.mesh.face_order.astype(np.int32)
        self._setup_gl()

    # -- setup -------------------------------------------------------------------------
    def _setup_gl(self) -> None:
        from OpenGL import GL

        from mocagen.render.gl import compile_program, create_framebuffer

        self.program = compile_program(_sources(self.exact))
        self._uniforms = {n: GL.glGetUniformLocation(self.program, n) for n in ("R", "t", "P")}
        colors = ["rgba8", "r32f"] + (["r32i", "rgba32f"] if self.exact else [])
        self._colors = colors
        self.fbo, self._renderbuffers = create_framebuffer(self.width, self.height, colors)
        self._fbos = [self.fbo]
        self._draw_buffers = [GL.GL_COLOR_ATTACHMENT0 + i for i in range(len(colors))]
        if not self.want_depth and not self.exact:
            self._draw_buffers[1] = GL.GL_NONE
        self.vao = GL.glGenVertexArrays(1)
        GL.glBindVertexArray(self.vao)
        m = self.mesh
        self._vbo_pos, vbo_uv, vbo_part, ebo = (int(b) for b in GL.glGenBuffers(4))
        self._buffers = [self._vbo_pos, vbo_uv, vbo_part, ebo]
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, self._vbo_pos)
        GL.glBufferData(GL.GL_ARRAY_BUFFER, self._positions.nbytes, None, GL.GL_DYNAMIC_DRAW)
        GL.glVertexAttribPointer(0, 3, GL.GL_FLOAT, GL.GL_FALSE, 0, None)
        GL.glEnableVertexAttribArray(0)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, vbo_uv)
        GL.glBufferData(GL.GL_ARRAY_BUFFER, m.uv.nbytes, m.uv, GL.GL_STATIC_DRAW)
        GL.glVertexAttribPointer(1, 2, GL.GL_FLOAT, GL.GL_FALSE, 0, None)
        GL.glEnableVertexAttribArray(1)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, vbo_part)
        GL.glBufferData(GL.GL_ARRAY_BUFFER, m.part.nbytes, m.part, GL.GL_STATIC_DRAW)
        GL.glVertexAttribIPointer(2, 1, GL.GL_UNSIGNED_INT, 0, None)
        GL.glEnableVertexAttribArray(2)
        GL.glBindBuffer(GL.GL_ELEMENT_ARRAY_BUFFER, ebo)
        GL.glBufferData(GL.GL_ELEMENT_ARRAY_BUFFER, m.faces.nbytes, m.faces, GL.GL_STATIC_DRAW)
        GL.glBindVertexArray(0)
        self._rgba = np.empty((self.height, self.width, 4), np.uint8)
        self._state_set = False
        # llvmpipe without rasterizer threads draws each frame at its flush, so frames in
        # flight overlap nothing and only spread the working set: one framebuffer is
        # faster (measured 2.75 vs 2.83 ms a frame at 224 px, 4.1 vs 4.7 at 512).
        renderer = GL.glGetString(GL.GL_RENDERER) or b""
        self.gl_strings = gl_strings()
        self.in_flight = 1 if b"llvmpipe" in renderer and os.environ.get("LP_NUM_THREADS") == "0" else 8

    def _bind_state(self) -> None:
        from OpenGL import GL

        if _BOUND[0] is self:
            return
        _BOUND[0] = self
        self.context.make_current()
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self.fbo)
        GL.glDrawBuffers(len(self._draw_buffers), self._draw_buffers)
        GL.glViewport(0, 0, self.width, self.height)
        GL.glDisable(GL.GL_BLEND)
        GL.glDisable(GL.GL_MULTISAMPLE)
        GL.glEnable(GL.GL_DEPTH_TEST)
        GL.glDepthFunc(GL.GL_LESS)
        if self.cull:
            GL.glEnable(GL.GL_CULL_FACE)
            GL.glCullFace(GL.GL_BACK)
            # Image y points down, so outside-CCW triangles are clockwise in window space.
            GL.glFrontFace(GL.GL_CW)
        else:
            GL.glDisable(GL.GL_CULL_FACE)
        GL.glPixelStorei(GL.GL_PACK_ALIGNMENT, 1)
        GL.glUseProgram(self.program)
        GL.glBindVertexArray(self.vao)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, self._vbo_pos)

    # -- per frame ---------------------------------------------------------------------
    def render(
        self, vertices: np.ndarray, K: np.ndarray, R: np.ndarray, t: np.ndarray,
        projection: str = "perspective", timings: dict[str, float] | None = None,
    ) -> RenderedFrame:  # fmt: skip
        """Render one posed body.

        Args:
            vertices: (V, 3) world positions of the template vertices.
            K: (3, 3) intrinsics of this image; R (3, 3), t (3,) world-to-camera (OpenCV).
            projection: "perspective" or "orthographic".
            timings: when given, the GL pipeline is synchronised between stages and
                seconds are added under "upload", "draw", "readback" (benchmarks only).
        """
        from OpenGL import GL

        t0 = time.perf_counter()
        self._bind_state()  # no-op unless another renderer drew since our last frame
        self._upload(vertices, K, R, t, projection)
        if timings is not None:
            GL.glFinish()
            t1 = time.perf_counter()
            timings["upload"] = timings.get("upload", 0.0) + t1 - t0
            t0 = t1
        self._draw()
        if timings is not None:
            GL.glFinish()
            t1 = time.perf_counter()
            timings["draw"] = timings.get("draw", 0.0) + t1 - t0
            t0 = t1
        frame = self._read()
        if timings is not None:
            timings["readback"] = timings.get("readback", 0.0) + time.perf_counter() - t0
        return frame

    def render_batch(
        self, vertices: np.ndarray, cameras: Sequence[Any], in_flight: int | None = None,
        out: dict[str, np.ndarray] | None = None, expanded: bool = False,
    ) -> list[RenderedFrame]:  # fmt: skip
        """Render T frames, up to ``in_flight`` of them in flight at once.

        Same pixels as T calls of render_frame; each frame goes to its own framebuffer and
        is flushed, so llvmpipe rasterizes frame k in its threads (or a GPU draws it) while
        this thread bins frame k + 1; frames are read back in order.

        Args:
            vertices: (T, V, 3) world positions; cameras: T FrameCamera-like (K, R, t, projection).
            in_flight: framebuffers in use; default ``self.in_flight`` (8, or 1 for
                llvmpipe with LP_NUM_THREADS=0).
            out: optional (T, ...) arrays by channel name (batch_arrays) that frames are read
                straight into (no per-frame arrays to stack); the returned frames' fields are
                then views of them.
            expanded: ``vertices`` are (T, N, 3) float32 render-mesh positions already (e.g.
                skinned with operator rows taken by ``self.mesh.vertex_index``): uploaded
                as they are, with no per-frame expansion.
        """
        from OpenGL import GL

        if len(vertices) != len(cameras):
            raise RenderError(f"render_batch: {len(vertices)} vertex frames but {len(cameras)} cameras")
        self._bind_state()
        slots = self._slots(max(1, int(self.in_flight if in_flight is None else in_flight)))
        frames: list[RenderedFrame] = []
        queue: deque[int] = deque()
        for k, cam in enumerate(cameras):
            if len(queue) == len(slots):
                frames.append(self._read(queue.popleft(), out, len(frames)))
            fbo = slots[k % len(slots)]
            GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, fbo)
            self._upload(vertices[k], cam.K, cam.R, cam.t, getattr(cam, "projection", "perspective"), expanded)
            self._draw()
            GL.glFlush()
            queue.append(fbo)
        while queue:
            frames.append(self._read(queue.popleft(), out, len(frames)))
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self.fbo)
        return frames

    def _slots(self, n: int) -> list[int]:
        """n framebuffers of this renderer's layout (the first is self.fbo)."""
        from OpenGL import GL

        from mocagen.render.gl import create_framebuffer

        while len(self._fbos) < n:
            fbo, rbs = create_framebuffer(self.width, self.height, self._colors)
            GL.glDrawBuffers(len(self._draw_buffers), self._draw_buffers)
            self._fbos.append(fbo)
            self._renderbuffers += rbs
        return self._fbos[:n]

    def _upload(self, vertices: np.ndarray, K: np.ndarray, R: np.ndarray, t: np.ndarray, projection: str,
                expanded: bool = False) -> None:  # fmt: skip
        from OpenGL import GL

        from mocagen.render.gl import projection_matrix

        if expanded:
            if vertices.shape != self._positions.shape:
                raise RenderError(f"vertices: expected render-mesh positions {self._positions.shape}, found {vertices.shape}")
            pos = np.ascontiguousarray(vertices, np.float32)
        else:
            pos = self.mesh.expand(vertices, out=self._positions)
        GL.glBufferSubData(GL.GL_ARRAY_BUFFER, 0, pos.nbytes, ctypes.c_void_p(pos.ctypes.data))
        P = projection_matrix(np.asarray(K, np.float64), self.width, self.height, self.near, self.far, projection)
        GL.glUniformMatrix3fv(self._uniforms["R"], 1, GL.GL_TRUE, np.asarray(R, np.float32))
        GL.glUniform3fv(self._uniforms["t"], 1, np.asarray(t, np.float32).reshape(3))
        GL.glUniformMatrix4fv(self._uniforms["P"], 1, GL.GL_TRUE, P)

    def _draw(self) -> None:
        from OpenGL import GL

        self._clear()
        GL.glDrawElements(GL.GL_TRIANGLES, self.mesh.faces.size, GL.GL_UNSIGNED_INT, None)

    def render_frame(self, vertices: np.ndarray, camera: Any, timings: dict[str, float] | None = None) -> RenderedFrame:
        """Render with a mocagen.geometry.projection.FrameCamera (its K, R, t, projection)."""
        return self.render(vertices, camera.K, camera.R, camera.t, camera.projection, timings)

    def _clear(self) -> None:
        from OpenGL import GL

        zero = np.zeros(4, np.float32)
        GL.glClearBufferfv(GL.GL_COLOR, 0, zero)
        if self._draw_buffers[1] != GL.GL_NONE:
            GL.glClearBufferfv(GL.GL_COLOR, 1, zero)
        if self.exact:
            GL.glClearBufferiv(GL.GL_COLOR, 2, np.full(4, -1, np.int32))
            GL.glClearBufferfv(GL.GL_COLOR, 3, zero)
        GL.glClearBufferfv(GL.GL_DEPTH, 0, np.ones(1, np.float32))

    def batch_arrays(self, n: int) -> dict[str, np.ndarray]:
        """Empty (n, ...) arrays of this renderer's channels, for render_batch(out=...)."""
        outputs = {**RENDER_OUTPUTS, DEPTH_MM: _DEPTH_MM_OUTPUT}
        return {c: np.empty((n, *outputs[c].resolved_shape(self.height, self.width)), outputs[c].dtype) for c in self.channels}

    def _read(self, fbo: int | None = None, arrays: dict[str, np.ndarray] | None = None, k: int = 0) -> RenderedFrame:
        """Read the frame in ``fbo``, into ``arrays[channel][k]`` when given."""
        from OpenGL import GL

        from mocagen.render.gl import read_attachment

        if fbo is not None:
            GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, fbo)
        H, W = self.height, self.width

        def dest(name: str, shape: tuple[int, ...], dtype: Any) -> np.ndarray:
            return arrays[name][k] if arrays is not None and name in arrays else np.empty(shape, dtype)

        out = RenderedFrame()
        if "iuv" in self.channels:
            read_attachment(0, "rgba8", self._rgba)
            out.iuv = cv2.cvtColor(self._rgba, cv2.COLOR_RGBA2RGB, dst=dest("iuv", (H, W, 3), np.uint8))
        if self.want_depth:
            depth = read_attachment(1, "r32f", dest("depth", (H, W), np.float32))
            if "depth" in self.channels:
                out.depth = depth
            if "depth_mm" in self.channels:
                out.depth_mm = depth_to_mm(depth, out=dest(DEPTH_MM, (H, W), np.uint16))
        if self.exact:
            face = read_attachment(2, "r32i", dest("face_id", (H, W), np.int32))
            if "face_id" in self.channels:
                fg = face >= 0  # GL primitive ids count render faces: map to template faces
                face[fg] = self._face_order[face[fg]]
                out.face_id = face
            if "barycentric" in self.channels:
                bary = read_attachment(3, "rgba32f", np.empty((H, W, 4), np.float32))[..., :3]
                # llvmpipe's interpolants sum to 1 only within ~1e-3: renormalise.
                total = bary.sum(axis=-1, keepdims=True)
                out.barycentric = np.divide(bary, total, out=dest("barycentric", (H, W, 3), np.float32), where=total > 0)
                out.barycentric[(total <= 0)[..., 0]] = 0.0
        return out

    def close(self) -> None:
        """Free this renderer's GL objects (the context stays for the process)."""
        from OpenGL import GL

        if getattr(self, "fbo", None):
            _BOUND[0] = None
            self.context.make_current()
            GL.glDeleteFramebuffers(len(self._fbos), self._fbos)
            GL.glDeleteRenderbuffers(len(self._renderbuffers), self._renderbuffers)
            GL.glDeleteBuffers(len(self._buffers), self._buffers)
            GL.glDeleteVertexArrays(1, [self.vao])
            GL.glDeleteProgram(self.program)
            self.fbo = 0

    def __enter__(self) -> IUVRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
