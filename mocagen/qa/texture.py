"""DensePose's texture transfer: paint an IUV image from a 24-chart atlas image.

The atlas layout is DensePose's (its texture-transfer notebook): 6 rows x 4 columns of
square charts; the chart of part p sits at atlas row (p - 1) mod 6, column (p - 1) div 6;
a pixel with 8-bit (U, V) takes the colour at chart row (255 - V) * (c - 1) / 255 and chart
column U * (c - 1) / 255, c the chart size (200 in DensePose's files). Any image laid out
this way paints built frames and DensePose output alike.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mocagen.errors import InputFileError
from mocagen.images import read_image

ROWS, COLS = 6, 4


def load_texture_atlas(path: str | Path) -> np.ndarray:
    """(6c, 4c, 3) uint8 BGR atlas image, or InputFileError naming the file."""
    import cv2

    img = read_image(path, cv2.IMREAD_COLOR, "an image (PNG, JPEG)")
    h, w = img.shape[:2]
    if h % ROWS or w % COLS or h // ROWS != w // COLS:
        raise InputFileError(path, None, f"a {ROWS} x {COLS} grid of square charts (height 6c, width 4c)",
                             f"{w} x {h} pixels")  # fmt: skip
    return img


def paint_iuv(iuv: np.ndarray, atlas: np.ndarray, background: tuple[int, int, int] = (0, 0, 0)) -> np.ndarray:
    """(..., H, W, 3) uint8 IUV (I, U*255, V*255) -> (..., H, W, 3) uint8 colours of the atlas
    (6c, 4c, 3); background pixels (I = 0) get ``background``."""
    iuv = np.asarray(iuv)
    c = atlas.shape[0] // ROWS
    part = iuv[..., 0].astype(np.int64)
    fg = (part > 0) & (part <= ROWS * COLS)
    p = np.where(fg, part, 1) - 1
    row = (255 - iuv[..., 2].astype(np.int64)) * (c - 1) // 255
    col = iuv[..., 1].astype(np.int64) * (c - 1) // 255
    out = atlas[c * (p % ROWS) + row, c * (p // ROWS) + col]
    out[~fg] = background
    return out
