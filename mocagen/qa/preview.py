"""Contact sheets of frames: IUV coloured by part, 2D joints and skeleton, captions,
and a shaded view of the same posed body beside each IUV tile.

The shaded view comes from ``mocagen.render.shaded`` (Lambert shading in the same GL
context as the IUV pass) through the frame's own K, R, t; without GL a numpy + OpenCV
painter's-algorithm fallback draws it.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from mocagen.body.skeleton import JOINT_NAMES, PARENTS
from mocagen.errors import MocagenError

# Joints drawn in the skeleton overlay (fingers left out: too small at 224 px).
_DRAWN = [j for j, n in enumerate(JOINT_NAMES) if not any(f in n for f in ("thumb", "index", "middle", "ring", "pinky"))]
CAPTION_PX = 30


def part_palette() -> np.ndarray:
    """(25, 3) uint8 BGR colour of each DensePose part (0 = black background)."""
    import cv2

    hsv = np.zeros((25, 1, 3), np.uint8)
    hsv[1:, 0, 0] = (np.arange(24) * 7) % 24 * (180 // 24)  # neighbouring parts get distant hues
    hsv[1:, 0, 1] = 200
    hsv[1:, 0, 2] = 255
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)[:, 0]


def colorize_iuv(iuv: np.ndarray) -> np.ndarray:
    """(H, W, 3) IUV -> (H, W, 3) uint8 BGR: hue = part, brightness modulated by U and V."""
    pal = part_palette().astype(np.float32)
    img = pal[iuv[..., 0].clip(0, 24)]
    shade = 0.55 + 0.25 * iuv[..., 1:2] / 255.0 + 0.2 * iuv[..., 2:3] / 255.0
    return (img * shade).clip(0, 255).astype(np.uint8)


def draw_skeleton(img: np.ndarray, joints2d: np.ndarray, visible: np.ndarray) -> np.ndarray:
    """Bones (parent-child lines) and joints (green visible, red hidden) drawn on ``img``."""
    import cv2

    pts = np.round(np.asarray(joints2d, np.float64)).astype(int)
    drawn = set(_DRAWN)
    for j in _DRAWN:
        p = int(PARENTS[j])
        if p > 0 and p in drawn:
            cv2.line(img, tuple(pts[p]), tuple(pts[j]), (255, 255, 255), 1, cv2.LINE_AA)
    for j in _DRAWN[1:]:
        cv2.circle(img, tuple(pts[j]), 2, (0, 220, 0) if visible[j] else (0, 0, 255), -1, cv2.LINE_AA)
    return img


def shaded_view(vertices: np.ndarray, faces: np.ndarray, K: np.ndarray, R: np.ndarray, t: np.ndarray,
                width: int, height: int) -> np.ndarray:
    """(H, W, 3) uint8 BGR flat-shaded body, faces drawn far to near."""
    import cv2

    cam = np.asarray(vertices, np.float64) @ np.asarray(R, np.float64).T + np.asarray(t, np.float64)
    uv = cam[:, :2] / np.maximum(cam[:, 2:3], 1e-6) @ np.asarray(K, np.float64)[:2, :2].T + np.asarray(K, np.float64)[:2, 2]
    tri = cam[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    centre = tri.mean(axis=1)
    facing = np.einsum("fc,fc->f", normal, -centre) > 0  # outward normal towards the camera
    light = np.clip(-normal[:, 2] * 0.8 + 0.2, 0.15, 1.0)
    img = np.full((height, width, 3), 40, np.uint8)
    order = np.argsort(-centre[:, 2])
    pix = np.round(uv[faces] * 4).astype(np.int32)  # 2 bits of sub-pixel precision
    for f in order[facing[order]]:
        g = int(255 * light[f])
        cv2.fillConvexPoly(img, pix[f], (g, int(g * 0.85), int(g * 0.7)), cv2.LINE_8, shift=2)
    return img


def shaded_panel(vertices: np.ndarray, faces: np.ndarray, fr: dict[str, np.ndarray], width: int, height: int) -> np.ndarray:
    """(H, W, 3) BGR shaded view: mocagen.render.shaded (GL, 2x supersampled) when a GL
    context can be had, else the numpy painter's-algorithm fallback."""
    global _GL_SHADED
    if _GL_SHADED:
        try:
            from mocagen.render.shaded import render_shaded

            K, R, t = (fr[k].astype(np.float64) for k in ("K", "R", "t"))
            rgb = render_shaded(vertices, faces, (K, R, t), (width, height), background=(40, 40, 40))
            return np.ascontiguousarray(rgb[..., ::-1])
        except (ImportError, MocagenError):
            _GL_SHADED = False
    return shaded_view(vertices, faces, fr["K"], fr["R"], fr["t"], width, height)


_GL_SHADED = True


def camera_caption(fr: dict[str, np.ndarray]) -> str:
    """Azimuth / elevation / distance of the camera around the pelvis, and the focal length."""
    R, t = fr["R"].astype(np.float64), fr["t"].astype(np.float64)
    d = -R.T @ t - fr["joints3d_world"][1].astype(np.float64)
    az = np.degrees(np.arctan2(d[0], d[2]))
    el = np.degrees(np.arcsin(d[1] / max(np.linalg.norm(d), 1e-9)))
    return f"az {az:.0f} el {el:.0f} d {np.linalg.norm(d):.1f}m f {fr['K'][0, 0]:.0f}px"


def frame_tile(fr: dict[str, np.ndarray], caption: str, template: Any = None, vertices: np.ndarray | None = None,
               texture: np.ndarray | None = None) -> np.ndarray:
    """One tile: IUV with skeleton, optionally the frame painted with a DensePose-layout
    texture atlas (qa.texture) and a shaded view beside it, captions below."""
    import cv2

    iuv = draw_skeleton(colorize_iuv(fr["iuv"]), fr["joints2d"], fr["joints_vis"])
    H, W = iuv.shape[:2]
    panels = [iuv]
    if texture is not None:
        from mocagen.qa.texture import paint_iuv

        panels.append(paint_iuv(fr["iuv"], texture))
    if template is not None and vertices is not None:
        panels.append(shaded_panel(vertices, template.faces, fr, W, H))
    top = np.concatenate(panels, axis=1)
    text = np.zeros((CAPTION_PX, top.shape[1], 3), np.uint8)
    scale = 0.33 if W < 300 else 0.45
    for k, line in enumerate([caption, camera_caption(fr)]):
        cv2.putText(text, line, (3, 12 + 14 * k), cv2.FONT_HERSHEY_SIMPLEX, scale, (230, 230, 230), 1, cv2.LINE_AA)
    return np.concatenate([top, text], axis=0)


def contact_sheet(tiles: list[np.ndarray], cols: int = 4) -> np.ndarray:
    """Tiles (same size) in a grid, 2 px gaps."""
    if not tiles:
        raise ValueError("no frames to preview")
    h, w = tiles[0].shape[:2]
    rows = (len(tiles) + cols - 1) // cols
    cols = min(cols, len(tiles))
    sheet = np.full((rows * (h + 2), cols * (w + 2), 3), 90, np.uint8)
    for i, tile in enumerate(tiles):
        r, c = divmod(i, cols)
        sheet[r * (h + 2) : r * (h + 2) + h, c * (w + 2) : c * (w + 2) + w] = tile
    return sheet


def write_png(path: Path, img: np.ndarray) -> Path:
    """Write ``img`` (BGR) as a PNG; MocagenError naming the path when it cannot be written."""
    import cv2

    from mocagen.files import write_atomic

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        ok, buf = cv2.imencode(".png", img)
        reason = "the PNG encoder refused it"
        if ok:
            write_atomic(path, buf.tobytes())
    except (OSError, cv2.error) as exc:
        ok, reason = False, str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    if not ok:
        writable = os.access(path.parent, os.W_OK) if path.parent.is_dir() else False
        raise MocagenError(f"{path}: expected a PNG written there, found {reason if writable else 'no writable directory'}"
                           "; pass --out PATH on writable storage")
    return path


def writable_dir(path: Path) -> bool:
    """True when files can be created in the directory ``path`` (False on read-only storage)."""
    return path.is_dir() and os.access(path, os.W_OK | os.X_OK)


def write_gif(path: Path, frames: Iterable[np.ndarray], fps: float = 15.0) -> Path:
    """Animated GIF of BGR frames (needs Pillow)."""
    from mocagen.errors import require

    image = require("PIL.Image", "preview", "GIF previews")
    imgs = [image.fromarray(np.ascontiguousarray(f[..., ::-1])) for f in frames]
    imgs[0].save(path, save_all=True, append_images=imgs[1:], duration=int(1000 / fps), loop=0)
    return path


def posed_vertices(template: Any, fr: dict[str, np.ndarray]) -> np.ndarray | None:
    from mocagen.body.lbs import pose_body

    if template is None:
        return None
    return pose_body(template, fr["pose"][None], fr["shape"], fr["root_translation"][None]).vertices[0]
