"""DensePose's per-box output grid: a frame sampled onto it and interpolated back.

DensePose-RCNN predicts each detected person on a fixed ``n`` x ``n`` grid over its box
(ROIAlign: anisotropic for a tall box) and upsamples part scores and U, V bilinearly; a
pixel's part is the argmax. :func:`sample_grid` takes a built frame onto such a grid,
:func:`upsample` brings a grid back onto the frame's pixels as DensePose does (optionally
through the resolution of the photograph the person was detected in). Used by :mod:`mocagen.train.corrupt`; numpy + OpenCV only.

Shapes: frames (H, W, 3) uint8 (I, U * 255, V * 255); grids (ny, nx, 3) uint8, the same
channels; boxes [x0, y0, x1, y1] float64 in pixel-edge coordinates (pixel i spans [i, i + 1)).
"""

from __future__ import annotations

import math

import cv2
import numpy as np


def sample_grid(iuv: np.ndarray, box: np.ndarray, n: tuple[int, int], disp: np.ndarray | None) -> np.ndarray:
    """(ny, nx, 3) uint8: ``iuv`` sampled (nearest) at the cell centres of ``box``, moved by
    ``disp`` (2, ny, nx) cells; samples outside the image are background."""
    nx, ny = n
    sx, sy = (box[2] - box[0]) / nx, (box[3] - box[1]) / ny
    gx = (np.arange(nx) + 0.5)[None, :].repeat(ny, 0)
    gy = (np.arange(ny) + 0.5)[:, None].repeat(nx, 1)
    if disp is not None:
        gx, gy = gx + disp[0], gy + disp[1]
    px = np.floor(box[0] + gx * sx).astype(np.intp)
    py = np.floor(box[1] + gy * sy).astype(np.intp)
    H, W = iuv.shape[:2]
    ok = (px >= 0) & (px < W) & (py >= 0) & (py < H)
    out = iuv[py.clip(0, H - 1), px.clip(0, W - 1)]
    out[~ok] = 0
    return out


def _part_maps(grid: np.ndarray, score_sigma: float, uv_sigma: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Per-label maps of a grid (ny, nx, 3): scores (my, mx, C) (one-hot labels blurred by
    ``score_sigma`` cells), U, V sums (my, mx, 2 C) and weights (my, mx, C) (one-hot times U,
    V and one-hot, blurred by ``uv_sigma`` cells: U = sum / weight is U averaged within the
    part), and the decimation d (the maps are on a grid of (ny / d, nx / d) cells).

    Blurs of at least a cell remove what a grid of twice the cell could not hold, so they
    run on the grid area-averaged 2 x 2 (4 times fewer cells, half the kernel)."""
    ny, nx = grid.shape[:2]
    present, index = np.unique(grid[..., 0], return_inverse=True)
    C = len(present)
    d = 2 if min(score_sigma, uv_sigma) >= 1.0 and min(nx, ny) >= 32 and nx % 2 == ny % 2 == 0 else 1
    my, mx = ny // d, nx // d
    # one-hot, one-hot * U, one-hot * V, each cell's label counted in its d x d block (bincount, no one-hot)
    rows, cols = np.arange(ny) // d, np.arange(nx) // d
    key = index.reshape(ny, nx) * (my * mx) + rows[:, None] * mx + cols[None, :]
    n = C * my * mx
    sums = [np.bincount(key.ravel(), weights=wt, minlength=n)[:n] for wt in (None, grid[..., 1].ravel(), grid[..., 2].ravel())]
    stack = (np.stack(sums).reshape(3 * C, my, mx).transpose(1, 2, 0) / (d * d)).astype(np.float32)

    def blur(a: np.ndarray, sigma: float) -> np.ndarray:
        if sigma <= 0:
            return a
        s = math.sqrt(max(sigma**2 - (0.25 if d == 2 else 0.0), 1e-6)) / d  # the 2 x 2 mean already blurred
        return cv2.GaussianBlur(a, (0, 0), s, borderType=cv2.BORDER_REPLICATE).reshape(*a.shape[:2], -1)

    scores = blur(np.ascontiguousarray(stack[..., :C]), score_sigma)
    weighted = blur(stack, uv_sigma)
    return present, scores, weighted, d


def upsample(grid: np.ndarray, box: np.ndarray, shape: tuple[int, int], score_sigma: float, uv_sigma: float,
             native: float = 0.0, uv_noise: float = 0.0, rng: np.random.Generator | None = None) -> np.ndarray:  # fmt: skip
    """(H, W, 3) uint8: the box grid (ny, nx, 3) brought onto the frame's pixels inside
    ``box``, background outside, as DensePose upsamples its output: each part's score map
    (its one-hot labels blurred by ``score_sigma`` cells: a network's scores vary smoothly) and
    U, V maps (averaged within the part over ``uv_sigma`` cells) interpolated bilinearly, the
    pixel's part the one of largest score, its U, V that part's.

    ``native`` > 0: the box is first rendered at ``native`` pixels on its longer side (the
    person in the photograph DensePose ran on) and then resized to the frame's box with
    nearest neighbour, as ``mocagen predict`` crops a person; only the photograph's pixels
    that resize picks are computed. ``uv_noise``: Gaussian noise (0..255 scale, drawn from
    ``rng``) added to every part's U and V maps, one value per map cell."""
    H, W = shape
    ny, nx = grid.shape[:2]
    bw, bh = box[2] - box[0], box[3] - box[1]
    c0, c1 = int(max(0, math.floor(box[0]))), int(min(W, math.ceil(box[2])))
    r0, r1 = int(max(0, math.floor(box[1]))), int(min(H, math.ceil(box[3])))
    out = np.zeros((H, W, 3), np.uint8)
    if c1 <= c0 or r1 <= r0:
        return out
    cx, cy = np.arange(c0, c1) + 0.5, np.arange(r0, r1) + 0.5
    inside = ((cx > box[0]) & (cx < box[2]))[None, :] & ((cy > box[1]) & (cy < box[3]))[:, None]
    fx, fy = (cx - box[0]) / bw, (cy - box[1]) / bh  # share of the box
    if native > 0:
        nw, nh = (max(1, int(round(v * native / max(bw, bh)))) for v in (bw, bh))
        fx = (np.floor(fx * nw).clip(0, nw - 1) + 0.5) / nw
        fy = (np.floor(fy * nh).clip(0, nh - 1) + 0.5) / nh
    present, scores, weighted, d = _part_maps(grid, score_sigma, uv_sigma)
    C = len(present)
    if uv_noise > 0 and rng is not None:  # U = sum / weight moves by the noise
        weighted[..., C:] += rng.normal(0.0, uv_noise, weighted[..., C:].shape).astype(np.float32) * np.tile(
            weighted[..., :C], 2)  # fmt: skip
    h, w = inside.shape
    mx = np.ascontiguousarray(np.broadcast_to((fx * nx / d - 0.5).astype(np.float32)[None, :], (h, w)))
    my = np.ascontiguousarray(np.broadcast_to((fy * ny / d - 0.5).astype(np.float32)[:, None], (h, w)))

    def at(a: np.ndarray) -> np.ndarray:
        return cv2.remap(a, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).reshape(h, w, -1)

    best = at(scores).argmax(-1)[..., None]
    maps = at(weighted)
    weight = np.take_along_axis(maps[..., :C], best, -1)
    u = np.take_along_axis(maps[..., C : 2 * C], best, -1) / np.maximum(weight, 1e-6)
    v = np.take_along_axis(maps[..., 2 * C :], best, -1) / np.maximum(weight, 1e-6)
    region = np.concatenate([present[best].astype(np.float32), u, v], -1)
    region = np.rint(region).clip(0, 255).astype(np.uint8)
    region[~inside | (region[..., 0] == 0)] = 0
    out[r0:r1, c0:c1] = region
    return out


def paste_grid(grid: np.ndarray, box: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """The pixel grid of the box (``box_px`` = 0) back into a frame of ``shape``."""
    H, W = shape
    out = np.zeros((H, W, 3), np.uint8)
    x0, y0 = int(math.floor(box[0])), int(math.floor(box[1]))
    h, w = min(grid.shape[0], H - y0), min(grid.shape[1], W - x0)
    out[y0 : y0 + h, x0 : x0 + w] = grid[:h, :w]
    return out
