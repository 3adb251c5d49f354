"""Frame renderers behind one interface (``frames.FrameRenderer``), one per worker process.

* ``gl``: the off-screen IUV rasterizer of ``mocagen.render`` (EGL or OSMesa), one GL
  context per process, created on first use and reused for every later job.
* ``stub``: no GL; draws each joint as a disc with a made-up part label. Only for
  testing the pipeline (plans, shards, resume, parallel and Dask runs) where GL is
  unavailable; its images are not IUV renderings.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mocagen.errors import RecipeError, RenderError
from mocagen.shards.channels import RENDER_OUTPUTS, render_outputs

_RENDERERS: dict[tuple[Any, ...], Any] = {}


class StubRenderer:
    """Discs at the projected joints of a ``template``-shaped body (no GL)."""

    def __init__(self, template: Any, width: int, height: int) -> None:
        self.template = template
        self.width, self.height = width, height
        self.groups = np.asarray(template.skin_indices[:, 0], np.int64)
        self.joint_index = np.arange(58)
        self.gl_strings = {"gl_vendor": "none", "gl_renderer": "stub (no GL)", "gl_version": "none"}

    def render(self, vertices: np.ndarray, K: np.ndarray, R: np.ndarray, t: np.ndarray) -> dict[str, np.ndarray]:
        import cv2

        cam = np.asarray(vertices, np.float64) @ R.T + t
        uv = cam[:, :2] / np.maximum(cam[:, 2:3], 1e-6) @ K[:2, :2].T + K[:2, 2]
        iuv = np.zeros((self.height, self.width, 3), np.uint8)
        depth = np.zeros((self.height, self.width), np.float32)
        face = np.full((self.height, self.width), -1, np.int32)
        order = np.argsort(-cam[:, 2])  # far to near: nearer discs overwrite
        for v in order[:: max(1, len(order) // 400)]:
            x, y = int(round(uv[v, 0])), int(round(uv[v, 1]))
            if not (0 <= x < self.width and 0 <= y < self.height):
                continue
            part = 1 + int(self.groups[v]) % 24
            color = (part, (x * 255) // max(1, self.width - 1), (y * 255) // max(1, self.height - 1))
            cv2.circle(iuv, (x, y), 3, color, -1)
            cv2.circle(depth, (x, y), 3, float(cam[v, 2]), -1)
            cv2.circle(face, (x, y), 3, int(v % max(1, len(self.template.faces))), -1)
        bary = np.zeros((self.height, self.width, 3), np.float32)
        bary[face >= 0] = 1.0 / 3.0
        return {"iuv": iuv, "depth": depth, "face_id": face, "barycentric": bary}

    def render_batch(self, vertices: np.ndarray, cameras: list[Any], expanded: bool = False) -> dict[str, np.ndarray]:
        if expanded:
            raise RenderError("stub renderer: expected template vertices (it has no render mesh), found expanded=True")
        frames = [self.render(v, c.K, c.R, c.t) for v, c in zip(vertices, cameras, strict=True)]
        return {k: np.stack([f[k] for f in frames]) for k in frames[0]}


class GLRenderer:
    """Adapter over mocagen.render.iuv.IUVRenderer: renders what the recipe's channels are
    made from (mocagen.shards.channels), and depth always (joint visibility)."""

    def __init__(self, template: Any, width: int, height: int, channels: tuple[str, ...], platform: str) -> None:
        import os

        from mocagen.render.iuv import IUVRenderer

        if platform != "auto":
            os.environ["MOCAGEN_GL"] = platform
        self.impl = IUVRenderer(template, width, height, channels=render_outputs(channels, also=("iuv", "depth")))
        self.gl_strings = self.impl.gl_strings

    def render(self, vertices: np.ndarray, K: np.ndarray, R: np.ndarray, t: np.ndarray, projection: str = "perspective") -> dict[str, np.ndarray]:
        return _as_dict(self.impl.render(vertices, K, R, t, projection))

    @property
    def vertex_index(self) -> np.ndarray:
        """(N,) template vertex of each render-mesh vertex (see render_batch's ``expanded``)."""
        return self.impl.mesh.vertex_index

    def render_batch(self, vertices: np.ndarray, cameras: list[Any], expanded: bool = False) -> dict[str, np.ndarray]:
        """T frames (same pixels as T render calls), read straight into (T, ...) arrays.
        ``expanded``: vertices are (T, N, 3) in render-mesh order (``vertex_index``)."""
        out = self.impl.batch_arrays(len(cameras))
        self.impl.render_batch(vertices, cameras, out=out, expanded=expanded)
        return out


def _as_dict(frame: Any) -> dict[str, np.ndarray]:
    return {k: v for k in RENDER_OUTPUTS if (v := getattr(frame, k)) is not None}


def get_renderer(engine: str, template: Any, width: int, height: int, channels: tuple[str, ...], platform: str) -> Any:
    """The process's renderer for these settings (created once, then reused)."""
    key = (engine, template.content_hash, width, height, channels, platform)
    if key not in _RENDERERS:
        if engine == "stub":
            _RENDERERS[key] = StubRenderer(template, width, height)
        elif engine == "gl":
            _RENDERERS[key] = GLRenderer(template, width, height, channels, platform)
        else:
            raise RecipeError(f"render.engine: expected 'gl' or 'stub', found {engine!r}")
    return _RENDERERS[key]
