"""DensePose-like corruption of built IUV frames (``augment.densepose``, ``evaluate --corrupt``).

DensePose-RCNN predicts each detected person on a fixed ``box_px`` x ``box_px`` grid over
its box and upsamples it (:mod:`mocagen.train.densepose_grid`); its errors are made on that
grid. :func:`corrupt_iuv` follows the same path, each stage with its parameters
(:class:`CorruptionParams`; lengths on the grid are in cells):

1. second person (``second_prob``): a shifted, scaled (half the time mirrored) copy of the
   person, or of ``other``'s, pasted behind it, in front of it, or in front as background
   (an occluder the instance map gave to someone else);
2. the box: the person's pixel box grown by ``box_margin`` of its size; truncation
   (``truncate_prob``) moves one side in by up to ``truncate_max`` of the box; nothing
   outside the box survives;
3. sampling onto the grid, optionally through a smooth random displacement field of
   ``jitter_px`` cells correlated over ``jitter_cell`` cells (wavy borders);
4. label errors on the grid: a whole arm or leg swapped left/right (``lr_swap_prob``); each
   hand and foot dropped with ``drop_prob``, and with ``drop_prob`` one head half (it becomes
   the other half or background, even odds); blobs covering about ``swap_share`` of the person relabelled to
   the left/right partner part (for a share ``swap_lr_share`` of the parts, drawn per frame)
   or the front/back one, whichever exists (``swap_prob``, islands); each part growing by
   1..``encroach_px`` cells over its neighbours with ``encroach_prob`` (per-part border
   jitter; it brings its U, V); holes (``hole_prob``, up to ``hole_count`` ellipses of about
   ``hole_px`` cells);
5. upsampling as DensePose does: each part's score map (its one-hot cells blurred by
   ``score_sigma`` cells) and U, V maps (averaged within the part over ``uv_sigma`` cells,
   plus Gaussian noise ``uv_noise``, 0..255 scale, per map cell) interpolated bilinearly; a
   pixel takes the part of largest score and that part's U, V. The box is rendered at the
   person's size in the photograph (longer side drawn log-uniformly from ``native_px``) and
   resized to the frame with nearest neighbour, as ``mocagen predict`` crops a person;
6. per-pixel U, V noise (``uv_pixel_noise``) and quantisation to ``uv_levels`` levels.

``box_px`` = 0 keeps the frame's own pixels (no grid). Every stage draws from its own
generator, seeded from ``rng`` in a fixed order, so switching one stage off leaves the
draws of the others unchanged. numpy + OpenCV only.

Shapes: iuv (H, W, 3) uint8 (I, U * 255, V * 255), I in 0..24, background all zero.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import cv2
import numpy as np

from mocagen.body.atlas import PART_FLIP, SEGMENTS
from mocagen.train.densepose_grid import paste_grid, sample_grid, upsample

NUM_LABELS = 25
HANDS_FEET = (3, 4, 5, 6)
HEAD_HALVES = (23, 24)
_STAGES = ("second", "box", "jitter", "labels", "swap", "encroach", "holes", "uv", "native")


def _partner_tables() -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """(25,) front/back partner of each part (itself where none), (25,) left/right partner
    (PART_FLIP), and per limb (arm, leg) the parts of both sides (a whole-limb swap)."""
    fb = np.arange(NUM_LABELS)
    limbs: dict[str, list[int]] = {"arm": [], "leg": []}
    for seg in SEGMENTS:
        if seg.split == "front_back":
            back, front = seg.parts
            fb[back], fb[front] = front, back
        for limb in limbs:
            if seg.name.endswith((f"upper_{limb}", f"lower_{limb}", "hand" if limb == "arm" else "foot")):
                limbs[limb] += list(seg.parts)
    return fb, np.asarray(PART_FLIP, np.int64), [np.array(sorted(v)) for v in limbs.values()]


FRONT_BACK, LEFT_RIGHT, LIMB_PARTS = _partner_tables()


@dataclass(frozen=True)
class CorruptionParams:
    """Parameters of :func:`corrupt_iuv` (config ``augment.densepose_params``); grid lengths
    are cells of the ``box_px`` grid, probabilities per frame unless said otherwise.
    Defaults: calibrated on DensePose's real estimate (docs/predict.md)."""

    box_px: int = 112
    box_margin: float = 0.05
    second_prob: float = 0.05
    truncate_prob: float = 0.2
    truncate_max: float = 0.5
    jitter_px: float = 0.0
    jitter_cell: float = 16.0
    lr_swap_prob: float = 0.1
    drop_prob: float = 0.15
    swap_prob: float = 0.5
    swap_share: float = 0.03
    swap_lr_share: float = 0.5
    swap_cell: float = 16.0
    encroach_prob: float = 0.2
    encroach_px: int = 2
    hole_prob: float = 0.1
    hole_count: int = 2
    hole_px: float = 5.0
    uv_sigma: float = 2.0
    uv_noise: float = 0.0
    score_sigma: float = 2.0
    native_px: tuple[float, float] = (225.0, 450.0)
    uv_pixel_noise: float = 0.0
    uv_levels: int = 256

    def check(self, key: str = "augment.densepose_params") -> str | None:
        """The first bad value as 'KEY.FIELD: expected ..., found ...', or None."""
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, tuple):
                continue
            if f.name.endswith(("_prob", "_share", "_max")) and not 0.0 <= v <= 1.0:
                return f"{key}.{f.name}: expected a probability in [0, 1], found {v}"
            if isinstance(v, (int, float)) and not math.isfinite(v) or v < 0:
                return f"{key}.{f.name}: expected a finite value >= 0, found {v}"
        if self.box_px != 0 and self.box_px < 8:
            return f"{key}.box_px: expected 0 (no resampling) or a grid of at least 8 cells, found {self.box_px}"
        if not 2 <= self.uv_levels <= 256:
            return f"{key}.uv_levels: expected an int in 2..256 (256: no quantisation), found {self.uv_levels}"
        lo, hi = self.native_px
        if not (lo == hi == 0 or 0 < lo <= hi):
            return f"{key}.native_px: expected [lo, hi] pixels with 0 < lo <= hi, or [0, 0] (off), found {list(self.native_px)}"
        for name in ("jitter_cell", "swap_cell"):
            if getattr(self, name) < 1:
                return f"{key}.{name}: expected at least 1 cell, found {getattr(self, name)}"
        return None

def smooth_noise(rng: np.random.Generator, shape: tuple[int, int], cell: float) -> np.ndarray:
    """(h, w) float32 Gaussian noise of unit-scale values, correlated over ``cell`` pixels
    (a coarse grid of normal draws, bicubically upsampled)."""
    h, w = shape
    gh, gw = max(2, math.ceil(h / cell) + 1), max(2, math.ceil(w / cell) + 1)
    coarse = rng.standard_normal((gh, gw)).astype(np.float32)
    return cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC)


def _blobs(rng: np.random.Generator, shape: tuple[int, int], share: float, cell: float) -> np.ndarray:
    """(h, w) bool: smooth random blobs covering ``share`` of the grid."""
    if share <= 0:
        return np.zeros(shape, bool)
    n = smooth_noise(rng, shape, cell)
    return n > np.quantile(n, 1.0 - share)


def _second_person(iuv: np.ndarray, rng: np.random.Generator, other: np.ndarray | None) -> np.ndarray:
    """The frame with a shifted, scaled copy of a person (``other``'s or its own) behind or in front."""
    src = iuv if other is None else other
    ys, xs = np.nonzero(src[..., 0])
    ty, tx = np.nonzero(iuv[..., 0])
    if not len(ys) or not len(ty):
        return iuv
    H, W = iuv.shape[:2]
    a = rng.uniform(0.8, 1.2)
    w = xs.max() - xs.min() + 1
    shift = rng.choice([-1.0, 1.0]) * rng.uniform(0.3, 0.8) * (tx.max() - tx.min() + 1)
    c_src = np.array([(xs.min() + xs.max()) / 2, (ys.min() + ys.max()) / 2])
    c_dst = np.array([(tx.min() + tx.max()) / 2 + shift, (ty.min() + ty.max()) / 2 + rng.uniform(-0.1, 0.1) * w])
    M = np.array([[a, 0.0, 0.0], [0.0, a, 0.0]])
    M[:, 2] = c_dst - a * c_src
    copy = cv2.warpAffine(src, M, (W, H), flags=cv2.INTER_NEAREST, borderValue=0)
    if rng.random() < 0.5:  # mirrored about its own centre: labels through the left/right table
        x0 = int(round(c_dst[0]))
        idx = np.clip(2 * x0 - np.arange(W), 0, W - 1)
        copy = copy[:, idx]
        copy[..., 0] = LEFT_RIGHT[copy[..., 0].astype(np.intp)]
    fg, cfg = iuv[..., 0] > 0, copy[..., 0] > 0
    where = rng.choice(3)  # 0 behind, 1 in front, 2 in front as background
    if where == 0:
        return np.where((cfg & ~fg)[..., None], copy, iuv)
    return np.where(cfg[..., None], copy if where == 1 else 0, iuv).astype(np.uint8)


def _box(fg: np.ndarray, margin: float, trunc: tuple[int, float] | None) -> np.ndarray:
    """[x0, y0, x1, y1] pixel-edge box of ``fg`` grown by ``margin`` of its size per side,
    clipped to the image; ``trunc`` (side 0..3 = left, top, right, bottom; share) moves one side in."""
    ys, xs = np.nonzero(fg)
    H, W = fg.shape
    lo, hi = np.array([xs.min(), ys.min()], np.float64), np.array([xs.max() + 1, ys.max() + 1], np.float64)
    grow = margin * (hi - lo)
    lo, hi = np.maximum(lo - grow, 0), np.minimum(hi + grow, [W, H])
    box = np.concatenate([lo, hi])
    if trunc is not None:
        side, share = trunc
        axis = side % 2
        cut = share * (hi[axis] - lo[axis])
        box[side] += cut if side < 2 else -cut
    return box


def _label_errors(lab: np.ndarray, uv: np.ndarray, rngs: dict[str, np.random.Generator], p: CorruptionParams) -> np.ndarray:
    """Left/right limb swaps, dropped small parts, partner blobs, neighbour encroachment and
    holes on the grid labels ``lab`` (ny, nx) int64; returns new labels. A part that grows over its
    neighbours brings its U, V (``uv`` (ny, nx, 2) float32, updated in place)."""
    table = np.arange(NUM_LABELS)
    r = rngs["labels"]
    if r.random() < p.lr_swap_prob:
        parts = LIMB_PARTS[int(r.integers(len(LIMB_PARTS)))]
        table[parts] = LEFT_RIGHT[parts]
    for part in HANDS_FEET:
        if r.random() < p.drop_prob:
            table[part] = 0
    if r.random() < p.drop_prob:  # one head half goes: into the other half, or into the background
        half = HEAD_HALVES[int(r.integers(2))]
        table[half] = LEFT_RIGHT[half] if r.random() < 0.5 else 0
    lab = table[lab]
    fg = lab > 0
    r = rngs["swap"]
    if r.random() < p.swap_prob:
        share = r.uniform(0.5, 1.5) * p.swap_share
        pick = np.where(r.random(NUM_LABELS) < p.swap_lr_share, LEFT_RIGHT, FRONT_BACK)
        other = np.where(pick == LEFT_RIGHT, FRONT_BACK, LEFT_RIGHT)
        partner = np.where(pick == np.arange(NUM_LABELS), other, pick)  # the torso has no left/right partner
        blob = _blobs(r, lab.shape, share, p.swap_cell) & fg
        lab = np.where(blob, partner[lab], lab)
    lab = _encroach(lab, uv, rngs["encroach"], p)
    r = rngs["holes"]
    if r.random() < p.hole_prob and p.hole_px > 0:
        mask = np.zeros(lab.shape, np.uint8)
        ys, xs = np.nonzero(lab)
        for _ in range(int(r.integers(1, max(p.hole_count, 1) + 1)) if len(ys) else 0):
            at = int(r.integers(len(ys)))
            axes = tuple(max(1, int(round(v))) for v in r.uniform(0.5, 1.5, 2) * p.hole_px)
            cv2.ellipse(mask, (int(xs[at]), int(ys[at])), axes, float(r.uniform(0, 180)), 0, 360, 1, -1)
        lab = np.where(mask > 0, 0, lab)
    return lab


def _encroach(lab: np.ndarray, uv: np.ndarray, r: np.random.Generator, p: CorruptionParams) -> np.ndarray:
    """Each part, with ``encroach_prob``, grows by a disc of 1..``encroach_px`` cells over the
    parts around it (not over the background), with the U, V of its nearest cell."""
    if p.encroach_prob <= 0 or p.encroach_px <= 0:
        return lab
    present = [int(q) for q in np.unique(lab) if q > 0]
    for q in [q for q in r.permutation(present) if r.random() < p.encroach_prob]:
        rad = int(r.integers(1, p.encroach_px + 1))
        disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * rad + 1, 2 * rad + 1))
        mine = lab == q
        taken = (cv2.dilate(mine.astype(np.uint8), disc) > 0) & (lab > 0) & ~mine
        if not taken.any():
            continue
        # every cell of the part is its own zero of the distance transform: the label of a
        # taken cell names the part cell nearest to it
        _, near = cv2.distanceTransformWithLabels((~mine).astype(np.uint8), cv2.DIST_L2, 3,
                                                  labelType=cv2.DIST_LABEL_PIXEL)  # fmt: skip
        ys, xs = np.nonzero(mine)
        src = np.zeros(int(near.max()) + 1, np.intp)
        src[near[ys, xs]] = np.arange(len(ys))
        k = src[near[taken]]
        uv[taken] = uv[ys[k], xs[k]]
        lab = np.where(taken, q, lab)
    return lab


def corrupt_iuv(iuv: np.ndarray, rng: np.random.Generator, params: CorruptionParams | None = None,
                other: np.ndarray | None = None) -> np.ndarray:  # fmt: skip
    """A DensePose-like copy of a built frame (module docstring), deterministic in ``rng``.

    Args:
        iuv: (H, W, 3) uint8 built frame, one person.
        rng: its generator (e.g. ``np.random.default_rng([seed, index])``).
        params: the stages' parameters (default :class:`CorruptionParams`).
        other: optional (H, W, 3) uint8 frame whose person is the second person (default: a copy of this one).
    Returns:
        (H, W, 3) uint8, background all zero.
    """
    p = params or CorruptionParams()
    iuv = np.asarray(iuv)
    if iuv.ndim != 3 or iuv.shape[2] != 3 or iuv.dtype != np.uint8:
        raise ValueError(f"corrupt_iuv: expected (H, W, 3) uint8 IUV, found {iuv.dtype} {iuv.shape}")
    rngs = dict(zip(_STAGES, (np.random.default_rng(s) for s in rng.integers(0, 2**63, len(_STAGES))), strict=True))
    fg = iuv[..., 0] > 0
    if not fg.any():
        return iuv.copy()
    H, W = fg.shape
    r = rngs["box"]
    trunc = (int(r.integers(4)), float(r.uniform(0.05, p.truncate_max))) if r.random() < p.truncate_prob else None
    box = _box(fg, p.box_margin, trunc)  # the detector's box: from the person alone
    if not p.box_px:  # no grid: whole pixels, so the box's pixels are the frame's
        box = np.concatenate([np.floor(box[:2]), np.ceil(box[2:])])
    if rngs["second"].random() < p.second_prob:
        iuv = _second_person(iuv, rngs["second"], other)
    nx = p.box_px or max(1, int(round(box[2] - box[0])))
    ny = p.box_px or max(1, int(round(box[3] - box[1])))
    disp = None
    if p.jitter_px > 0:
        r = rngs["jitter"]
        disp = np.stack([smooth_noise(r, (ny, nx), p.jitter_cell) for _ in range(2)]) * p.jitter_px
    grid = sample_grid(iuv, box, (nx, ny), disp)
    uv = grid[..., 1:].astype(np.float32)
    lab = _label_errors(grid[..., 0].astype(np.int64), uv, rngs, p)
    r = rngs["uv"]
    if not p.box_px and p.uv_noise > 0:  # no part maps: the noise goes on the pixels of the box
        uv += r.normal(0.0, p.uv_noise, uv.shape).astype(np.float32)
    grid = np.concatenate([lab[..., None].astype(np.uint8), np.rint(uv).clip(0, 255).astype(np.uint8)], -1)
    grid[lab == 0] = 0
    if not p.box_px:
        return _finish_uv(paste_grid(grid, box, (H, W)), r, p)
    native = 0.0
    if p.native_px[1] > 0:
        lo, hi = p.native_px
        native = float(np.exp(rngs["native"].uniform(math.log(lo), math.log(hi))))
    return _finish_uv(upsample(grid, box, (H, W), p.score_sigma, p.uv_sigma, native, p.uv_noise, r), r, p)


def _finish_uv(out: np.ndarray, rng: np.random.Generator, p: CorruptionParams) -> np.ndarray:
    """Per-pixel U, V noise and quantisation on the foreground."""
    fg = out[..., 0] > 0
    if p.uv_pixel_noise <= 0 and p.uv_levels >= 256:
        return out
    uv = out[..., 1:][fg].astype(np.float32)
    if p.uv_pixel_noise > 0:
        uv += rng.normal(0.0, p.uv_pixel_noise, uv.shape).astype(np.float32)
    uv = uv.clip(0, 255)
    if p.uv_levels < 256:
        step = 255.0 / (p.uv_levels - 1)
        uv = np.rint(uv / step) * step
    out[..., 1:][fg] = np.rint(uv).clip(0, 255).astype(np.uint8)
    return out
