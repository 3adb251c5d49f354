"""The render mesh: the template split at part and UV seams, once per template.

A template vertex on a seam carries several (part, U, V) corners. The render mesh has
one vertex per unique (template vertex, part, U, V) corner, so U, V and the part are
static per-vertex attributes and each frame only uploads positions, expanded from the
posed template vertices by ``vertex_index``.

Faces are reordered for vertex locality (``vertex_cache_order``) and vertices numbered
by first use: llvmpipe shades a vertex once per reuse only while it is still in its small
vertex cache, so the template's own order shades 27,700 vertices a frame for 14,910
render vertices and this one 17,100 (5-7% less GL time at 224 px; the same pixels except
where two faces tie in the depth test, 2 pixels in 830 frames). Render
face k is template face ``face_order[k]``, with its corners in the template's order.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from mocagen.errors import RenderError

NUM_PARTS = 24


@dataclass(frozen=True, eq=False)
class RenderMesh:
    """Seam-split mesh.

    Attributes:
        vertex_index: (N,) int64 template vertex of each render vertex.
        uv: (N, 2) float32 (U, V) in [0, 1].
        part: (N,) uint32 DensePose part 1..24.
        faces: (F, 3) uint32 triangles over render vertices, in drawing order.
        face_order: (F,) int64 template face of each render face (GL primitive id k is
            template face face_order[k]).
        source_faces: (F, 3) int64 the template's triangles (template order).
        face_parts: (F,) uint8 part of each template face.
        num_source_vertices: V of the template.
    """

    vertex_index: np.ndarray
    uv: np.ndarray
    part: np.ndarray
    faces: np.ndarray
    face_order: np.ndarray
    source_faces: np.ndarray
    face_parts: np.ndarray
    num_source_vertices: int

    @property
    def num_vertices(self) -> int:
        return int(self.vertex_index.shape[0])

    def expand(self, vertices: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """(V, 3) template positions -> (N, 3) float32 render-vertex positions."""
        v = np.asarray(vertices, dtype=np.float32)
        if v.shape != (self.num_source_vertices, 3):
            raise RenderError(f"vertices: expected shape ({self.num_source_vertices}, 3), found {v.shape}")
        if out is None:
            out = np.empty((self.num_vertices, 3), np.float32)
        return np.take(v, self.vertex_index, axis=0, out=out)


def split_seams(faces: np.ndarray, face_parts: np.ndarray, corner_uv: np.ndarray, num_vertices: int | None = None) -> RenderMesh:
    """Build the render mesh.

    Args:
        faces: (F, 3) int triangles, counter-clockwise seen from outside.
        face_parts: (F,) int part 1..24 of each face.
        corner_uv: (F, 3, 2) float (U, V) of each face corner.
        num_vertices: V (default: faces.max() + 1).
    """
    faces = np.asarray(faces, np.int64)
    parts = np.asarray(face_parts)
    uv = np.asarray(corner_uv, np.float32)
    F = faces.shape[0]
    if faces.ndim != 2 or faces.shape[1] != 3 or parts.shape != (F,) or uv.shape != (F, 3, 2):
        raise RenderError(f"mesh: expected faces (F,3), face_parts (F,), corner_uv (F,3,2); found {faces.shape}, {parts.shape}, {uv.shape}")
    if F and (parts.min() < 1 or parts.max() > NUM_PARTS):
        raise RenderError(f"mesh: face_parts: expected 1..{NUM_PARTS}, found {parts.min()}..{parts.max()}")
    if F and not (np.isfinite(uv).all() and uv.min() >= 0 and uv.max() <= 1):
        raise RenderError(f"mesh: corner_uv: expected values in [0, 1], found {np.nanmin(uv)}..{np.nanmax(uv)}")
    V = int(faces.max()) + 1 if num_vertices is None else int(num_vertices)
    # 1. One key per corner: (vertex, part, U bits, V bits); identical corners share a vertex.
    keys = np.empty((F * 3, 4), np.int64)
    keys[:, 0] = faces.reshape(-1)
    keys[:, 1] = np.repeat(parts.astype(np.int64), 3)
    keys[:, 2:] = uv.reshape(-1, 2).view(np.int32)
    uniq, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    corner_uv = uv.reshape(-1, 2)[first]
    render_faces = inverse.reshape(F, 3)
    # 2. Drawing order for vertex locality, vertices renumbered by first use.
    order = vertex_cache_order(render_faces, len(uniq))
    drawn = render_faces[order]
    flat = drawn.reshape(-1)
    _, first_use = np.unique(flat, return_index=True)
    old_of_new = flat[np.sort(first_use)]
    new_of_old = np.empty(len(uniq), np.int64)
    new_of_old[old_of_new] = np.arange(len(old_of_new))
    return RenderMesh(
        vertex_index=uniq[old_of_new, 0].copy(), uv=np.ascontiguousarray(corner_uv[old_of_new], np.float32),
        part=uniq[old_of_new, 1].astype(np.uint32), faces=new_of_old[drawn].astype(np.uint32),
        face_order=order, source_faces=faces, face_parts=parts.astype(np.uint8), num_source_vertices=V,
    )  # fmt: skip


def vertex_cache_order(faces: np.ndarray, num_vertices: int, cache_size: int = 32) -> np.ndarray:
    """(F,) int64 face order with vertex locality: Tipsify (Sander, Nehab, Barczak, "Fast
    Triangle Reordering for Vertex Locality and Reduced Overdraw", SIGGRAPH 2007).

    Fans out around one vertex at a time, then moves to the adjacent vertex that is still
    in a modelled FIFO cache of ``cache_size`` entries and has faces left (dead-end: the
    most recent such vertex, else the next unfinished one in index order). Linear time;
    0.06 s for the template's 27,420 faces. Deterministic.
    """
    faces = np.asarray(faces, np.int64)
    F = len(faces)
    if F == 0:
        return np.zeros(0, np.int64)
    flat = faces.reshape(-1)
    counts = np.bincount(flat, minlength=num_vertices)
    start = np.concatenate([[0], np.cumsum(counts)]).tolist()
    adjacent = (np.argsort(flat, kind="stable") // 3).tolist()  # faces of each vertex, by start
    live, stamp = counts.tolist(), [0] * num_vertices
    corners = faces.tolist()
    emitted = [False] * F
    out: list[int] = []
    dead_end: list[int] = []
    time, cursor, fan = cache_size + 1, 0, int(flat.min())
    while fan >= 0:
        candidates = []
        for i in range(start[fan], start[fan + 1]):
            f = adjacent[i]
            if emitted[f]:
                continue
            emitted[f] = True
            out.append(f)
            for v in corners[f]:
                dead_end.append(v)
                candidates.append(v)
                live[v] -= 1
                if time - stamp[v] > cache_size:  # not in the cache: it enters now
                    stamp[v] = time
                    time += 1
        best, best_priority = -1, -1
        for v in candidates:
            if live[v] > 0:
                # still cached after emitting its remaining faces: the oldest such first
                priority = time - stamp[v] if time - stamp[v] + 2 * live[v] <= cache_size else 0
                if priority > best_priority:
                    best, best_priority = v, priority
        while best < 0 and dead_end:
            v = dead_end.pop()
            best = v if live[v] > 0 else -1
        while best < 0 and cursor < num_vertices:
            best = cursor if live[cursor] > 0 else -1
            cursor += 1
        fan = best
    return np.asarray(out, np.int64)


def as_render_mesh(mesh: Any) -> RenderMesh:
    """A RenderMesh from a RenderMesh, a Template, or a mapping / object with ``faces``,
    ``face_parts``, ``corner_uv`` (and optionally ``vertices``)."""
    if isinstance(mesh, RenderMesh):
        return mesh
    get = mesh.get if isinstance(mesh, dict) else lambda k, d=None: getattr(mesh, k, d)
    faces, parts, uv = get("faces"), get("face_parts"), get("corner_uv")
    if faces is None or parts is None or uv is None:
        raise RenderError(f"mesh: expected a Template or faces/face_parts/corner_uv, found {type(mesh).__name__}")
    verts = get("vertices")
    return split_seams(faces, parts, uv, None if verts is None else len(verts))
