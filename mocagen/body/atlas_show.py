"""A PNG of the IUV atlas for people to look at: the body coloured by part (front and
back, orthographic, painter's algorithm with cv2, no GL) above the 24 UV charts.

``write_atlas_png(vertices, faces, face_parts, corner_uv, path)``.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from mocagen.body.atlas import NUM_PARTS, PART_NAMES

# Base RGB per body segment; a pair's front (or left head half) is lighter, its back darker.
_SEGMENT_RGB = {
    (1, 2): (200, 60, 60), (3,): (150, 80, 200), (4,): (90, 60, 160), (5,): (140, 90, 40),
    (6,): (200, 140, 80), (7, 9): (230, 120, 30), (8, 10): (240, 90, 150), (11, 13): (30, 160, 160),
    (12, 14): (170, 50, 170), (17, 15): (40, 90, 220), (18, 16): (40, 190, 230),
    (19, 21): (50, 170, 60), (20, 22): (150, 170, 30), (23, 24): (230, 200, 40),
}  # fmt: skip


def part_colours() -> np.ndarray:
    """(25, 3) uint8 BGR colour of each part (0 = background, white): one hue per segment,
    front halves light, back halves dark."""
    rgb = np.full((NUM_PARTS + 1, 3), 255.0)
    for parts, base in _SEGMENT_RGB.items():
        c = np.array(base, dtype=np.float64)
        if len(parts) == 1:
            rgb[parts[0]] = c
        else:
            rgb[parts[0]] = 0.7 * c
            rgb[parts[1]] = 0.6 * c + 0.4 * 255
    return np.round(rgb[:, ::-1]).astype(np.uint8)


def _draw_view(vertices: np.ndarray, faces: np.ndarray, face_parts: np.ndarray, size: int, back: bool) -> np.ndarray:
    """(size, size, 3) uint8: orthographic view along -Z (front) or +Z (back), shaded."""
    import cv2
    v = vertices.astype(np.float64) * (np.array([-1.0, 1.0, -1.0]) if back else 1.0)
    tri = v[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.maximum(np.linalg.norm(normal, axis=1), 1e-30)[:, None]
    lo, hi = v.min(0), v.max(0)
    scale = 0.94 * size / max(hi[0] - lo[0], hi[1] - lo[1])
    centre = 0.5 * (lo + hi)
    px = np.stack([(tri[..., 0] - centre[0]) * scale + size / 2, (centre[1] - tri[..., 1]) * scale + size / 2], -1)
    img = np.full((size, size, 3), 255, np.uint8)
    colours = part_colours()[face_parts].astype(np.float64)
    shade = 0.45 + 0.55 * np.clip(normal[:, 2], 0, 1)
    # 1. Far to near; faces turned away are never drawn.
    order = np.argsort(tri[..., 2].mean(1))
    order = order[normal[order, 2] > 0]
    pts = np.round(px * 16).astype(np.int32)
    for f in order:
        cv2.fillConvexPoly(img, pts[f], (colours[f] * shade[f]).tolist(), cv2.LINE_8, 4)
    cv2.putText(img, "back" if back else "front", (10, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.9, (0, 0, 0), 2)
    return img


def _draw_chart(faces_uv: np.ndarray, part: int, size: int) -> np.ndarray:
    """(size, size, 3) uint8: one part's chart, V up, with its triangle edges."""
    import cv2
    img = np.full((size, size, 3), 255, np.uint8)
    cv2.rectangle(img, (0, 0), (size - 1, size - 1), (200, 200, 200), 1)
    pts = np.stack([faces_uv[..., 0] * (size - 1), (1.0 - faces_uv[..., 1]) * (size - 1)], -1)
    pts = np.round(pts * 16).astype(np.int32)
    light = (0.55 * part_colours()[part] + 0.45 * 255).tolist()
    for tri in pts:
        cv2.fillConvexPoly(img, tri, light, cv2.LINE_8, 4)
    cv2.polylines(img, list(pts), True, (60, 60, 60), 1, cv2.LINE_AA, 4)
    cv2.putText(img, f"{part} {PART_NAMES[part]}", (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (0, 0, 0), 1)
    return img


def atlas_image(
    vertices: np.ndarray, faces: np.ndarray, face_parts: np.ndarray, corner_uv: np.ndarray, cell: int = 220
) -> np.ndarray:
    """The whole picture as a (H, W, 3) uint8 BGR array: views on top, 6 x 4 charts below."""
    faces = np.asarray(faces, np.int64)
    face_parts = np.asarray(face_parts).astype(np.int64)
    cols, rows = 6, 4
    width = cols * cell
    view = width // 2
    top = np.hstack([_draw_view(vertices, faces, face_parts, view, back) for back in (False, True)])
    grid = np.full((rows * cell, width, 3), 255, np.uint8)
    for p in range(1, NUM_PARTS + 1):
        r, c = divmod(p - 1, cols)
        grid[r * cell:(r + 1) * cell, c * cell:(c + 1) * cell] = _draw_chart(corner_uv[face_parts == p], p, cell)
    return np.vstack([top, grid])


def write_atlas_png(
    vertices: np.ndarray, faces: np.ndarray, face_parts: np.ndarray, corner_uv: np.ndarray, path: str | os.PathLike[str]
) -> Path:
    """Write the atlas picture (front/back views coloured by part, the 24 UV charts) to ``path``."""
    import cv2

    from mocagen.files import write_atomic

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # PNG bytes whatever the name's extension (cv2.imwrite picks its encoder from it)
    ok, buf = cv2.imencode(".png", atlas_image(vertices, faces, face_parts, corner_uv))
    if not ok:
        raise OSError(f"{path}: the PNG encoder refused the atlas picture")
    return write_atomic(path, buf.tobytes())
