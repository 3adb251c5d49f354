"""The image channels, declared once (numpy only).

Each stored image dataset of a shard is one :class:`Channel`: its name, stored dtype and
per-frame shape, the recipe channel (``render.channels``) that enables it, the render
output it is made from and the conversion from that output to what is stored. The
renderer (``mocagen.render.iuv``: what it can produce, its arrays), the frame renderers
(``mocagen.render.engines``: what to ask for), the frame annotation
(``mocagen.render.frames``: the conversion), the shard schema, writer and reader
(``FRAME_FIELDS``), ``mocagen inspect`` and the channel table of docs/shards.md all read it.

Adding a channel: one ``Channel`` here (and its ``RenderOutput`` when the renderer learns
to produce something new), one row in the docs/shards.md table (``tests/shards/test_channels.py``
checks they agree).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

# Symbolic dimensions in shapes: H, W = image height, width (pixels).
Dim = int | str


@dataclass(frozen=True)
class RenderOutput:
    """One array the IUV pass produces per frame (``RenderedFrame`` field).

    Attributes:
        name: output name (``IUVRenderer`` channel).
        dtype: numpy dtype string.
        shape: per-frame shape ("H", "W" symbolic).
        units: what the values mean.
    """

    name: str
    dtype: str
    shape: tuple[Dim, ...]
    units: str

    def resolved_shape(self, height: int, width: int) -> tuple[int, ...]:
        dims = {"H": height, "W": width}
        return tuple(dims[d] if isinstance(d, str) else d for d in self.shape)


def depth_to_mm(metres: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Depth in metres -> uint16 millimetres, rounded, clipped to 0..65535 (0 stays 0 =
    background). ``out``: an (H, W) uint16 array to write into."""
    mm = np.clip(np.rint(np.asarray(metres) * 1000.0), 0, 65535)
    if out is None:
        return mm.astype(np.uint16)
    np.copyto(out, mm, casting="unsafe")
    return out


def _same(a: np.ndarray) -> np.ndarray:
    return a


def _to_float16(a: np.ndarray) -> np.ndarray:
    return np.asarray(a).astype(np.float16)


@dataclass(frozen=True)
class Channel:
    """One stored image dataset of a shard.

    Attributes:
        name: dataset name in the shard.
        dtype: stored numpy dtype string.
        shape: per-frame shape ("H", "W" symbolic).
        enabled_by: the ``render.channels`` entry that enables it ("iuv" is mandatory).
        source: the :data:`RENDER_OUTPUTS` entry it is made from.
        conversion: the conversion from ``source``, in words (docs/shards.md table).
        convert: that conversion, render output (T, ...) -> stored (T, ...) of ``dtype``.
        units: stored values' unit or encoding.
        doc: one-line meaning.
    """

    name: str
    dtype: str
    shape: tuple[Dim, ...]
    enabled_by: str
    source: str
    conversion: str
    convert: Callable[[np.ndarray], np.ndarray]
    units: str
    doc: str


# What the IUV pass produces, in its output order.
RENDER_OUTPUTS: dict[str, RenderOutput] = {
    o.name: o
    for o in (
        RenderOutput("iuv", "uint8", ("H", "W", 3), "I 0..24, round(U*255), round(V*255); 0 = background"),
        RenderOutput("depth", "float32", ("H", "W"), "camera z, metres; 0 = background"),
        RenderOutput("face_id", "int32", ("H", "W"), "template face index; -1 = background"),
        RenderOutput("barycentric", "float32", ("H", "W", 3), "perspective-correct weights of the face's corners"),
    )
}

# The stored image datasets, in the order they are written (before the ground truth).
IMAGE_CHANNELS: dict[str, Channel] = {
    c.name: c
    for c in (
        Channel("iuv", "uint8", ("H", "W", 3), "iuv", "iuv", "as rendered", _same,
                "I 0..24, U*255, V*255", "DensePose-style IUV image (channel 0 = I)"),
        Channel("depth", "uint16", ("H", "W"), "depth", "depth", "round(metres * 1000), clipped to 0..65535", depth_to_mm,
                "millimetres, 0 = background", "camera-frame z of the visible surface"),
        Channel("face_id", "int32", ("H", "W"), "face_id", "face_id", "as rendered", _same,
                "template face index, -1 = background", "visible triangle per pixel"),
        Channel("barycentric", "float16", ("H", "W", 3), "face_id", "barycentric", "float32 -> float16", _to_float16,
                "weights summing to 1", "surface point = sum_k b_k * vertices[faces[face_id, k]]"),
    )
}  # fmt: skip

# Recipe channels (``render.channels``), in declaration order; "iuv" is mandatory.
RECIPE_CHANNELS: tuple[str, ...] = tuple(dict.fromkeys(c.enabled_by for c in IMAGE_CHANNELS.values()))


def enabled_channels(recipe_channels: Iterable[str]) -> list[Channel]:
    """The stored image channels of a shard with ``recipe_channels`` enabled."""
    on = set(recipe_channels)
    return [c for c in IMAGE_CHANNELS.values() if c.enabled_by in on]


def render_outputs(recipe_channels: Iterable[str], also: Iterable[str] = ()) -> tuple[str, ...]:
    """The render outputs needed for ``recipe_channels`` plus ``also``, in
    :data:`RENDER_OUTPUTS` order."""
    need = {c.source for c in enabled_channels(recipe_channels)} | set(also)
    return tuple(name for name in RENDER_OUTPUTS if name in need)


def stored_images(images: dict[str, np.ndarray], recipe_channels: Iterable[str]) -> dict[str, np.ndarray]:
    """Render outputs (name -> (T, ...) array) -> the stored image datasets of
    ``recipe_channels`` (name -> (T, ...) array of the channel's dtype)."""
    return {c.name: c.convert(images[c.source]) for c in enabled_channels(recipe_channels)}
