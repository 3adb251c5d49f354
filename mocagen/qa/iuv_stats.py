"""What DensePose estimates look like, as numbers: statistics of IUV person crops.

The same code measures real DensePose output (people cropped as the builder crops) and
built frames, clean or corrupted (``mocagen.train.corrupt``), so the three can be set side
by side (``mocagen evaluate --corruption-stats``, docs/predict.md). Per person crop:

* roughness: per part of at least ROUGH_MIN_PX pixels, the perimeter of its mask over the
  perimeter of the mask smoothed (Gaussian, ROUGH_SIGMA_PX, thresholded at 0.5); contours
  traced through every border pixel (a diagonal step counts sqrt 2): 1.0 is as smooth as the
  smoothed mask; a diamond whose borders step in 1-pixel stairs measures 1.02, in 3-pixel
  blocks 1.28, in 6-pixel blocks 1.12 (the smoothing no longer rounds those off);
* area shares: each body region's share of the person's pixels (AREA_GROUPS: torso, head,
  upper and lower arms, hands, upper and lower legs, feet; front and back, left and right
  together, so the figure does not depend on which way people face);
* U, V high-frequency energy: mean |Laplacian| (3 x 3, 0..255 scale) of U and of V over
  part-interior pixels (the 3 x 3 neighbourhood in the same part, so part borders, where
  the charts jump, do not count);
* missing small parts: of the hands, feet and head halves (SMALL_PARTS), the share with
  fewer than MISSING_SHARE of the person's pixels;
* stray pixels: share of the person's pixels outside the largest 8-connected component of
  their part (islands left by swapped or broken labels);
* left/right crossings: of the pixel contacts between an upper and a lower limb part
  (upper arm with lower arm, upper leg with lower leg), the share joining opposite sides;
* holes: background pixels enclosed by the person, as a share of its pixels;
* U levels: distinct U values per part, median over parts (quantisation).

Shapes: iuv (H, W, 3) uint8 (I, U * 255, V * 255), 0 = background; one person per crop.
numpy + OpenCV only.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from mocagen.body.atlas import SEGMENTS

NUM_LABELS = 25
ROUGH_MIN_PX = 60
ROUGH_SIGMA_PX = 1.5
_SEGMENT_PARTS = {seg.name: seg.parts for seg in SEGMENTS}
SMALL_PARTS = tuple(sorted(p for name, parts in _SEGMENT_PARTS.items() if name.endswith(("hand", "foot", "head")) for p in parts))
MISSING_SHARE = 0.002
# (upper, lower) limb parts of each side, from the atlas's segments
_LIMBS = {f"{side}_{limb}": (_SEGMENT_PARTS[f"{side}_upper_{limb}"], _SEGMENT_PARTS[f"{side}_lower_{limb}"])
          for side in ("right", "left") for limb in ("arm", "leg")}  # fmt: skip
_PAIRS = (("right_arm", "left_arm"), ("right_leg", "left_leg"))
AREA_GROUPS = {
    "torso": (1, 2), "head": (23, 24), "upper arms": (15, 16, 17, 18), "lower arms": (19, 20, 21, 22),
    "hands": (3, 4), "upper legs": (7, 8, 9, 10), "lower legs": (11, 12, 13, 14), "feet": (5, 6),
}  # fmt: skip


@dataclass
class CropStats:
    """Raw counts of one person crop (``measure_crop``)."""

    pixels: int
    area: np.ndarray  # (25,) int64 pixels per label
    roughness: dict[int, float]  # part -> perimeter ratio
    lap_sum: np.ndarray  # (2,) float64 sum |Laplacian| of U, V over interior pixels
    interior: int
    stray: int
    contacts: np.ndarray  # (25, 25) int64 symmetric counts of 4-neighbour label pairs
    holes: int
    u_levels: dict[int, int] = field(default_factory=dict)


def _perimeter(mask: np.ndarray) -> float:
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
    return float(sum(cv2.arcLength(c, True) for c in contours))


def part_roughness(mask: np.ndarray) -> float | None:
    """Perimeter of ``mask`` (H, W) bool over that of its smoothed copy; None when smoothing
    removes more than half of it (thin slivers)."""
    smooth = cv2.GaussianBlur(mask.astype(np.float32), (0, 0), ROUGH_SIGMA_PX) > 0.5
    if smooth.sum() < 0.5 * mask.sum():
        return None
    p_s = _perimeter(smooth)
    return _perimeter(mask) / p_s if p_s > 0 else None


def label_contacts(labels: np.ndarray) -> np.ndarray:
    """(25, 25) int64 symmetric counts of horizontally and vertically adjacent label pairs
    (a != b; labels (H, W) uint8 <= 24)."""
    lab = labels.astype(np.int64)
    out = np.zeros(NUM_LABELS * NUM_LABELS, np.int64)
    for a, b in ((lab[:, 1:], lab[:, :-1]), (lab[1:], lab[:-1])):
        diff = a != b
        out += np.bincount(a[diff] * NUM_LABELS + b[diff], minlength=NUM_LABELS * NUM_LABELS)
    m = out.reshape(NUM_LABELS, NUM_LABELS)
    return m + m.T


def _enclosed(fg: np.ndarray) -> int:
    """Background pixels of ``fg`` (H, W) bool not connected to the image border."""
    bg = (~fg).astype(np.uint8)
    _, comp = cv2.connectedComponents(bg, connectivity=4)
    border = np.unique(np.concatenate([comp[0], comp[-1], comp[:, 0], comp[:, -1]]))
    return int(((comp > 0) & ~np.isin(comp, border)).sum())


def measure_crop(iuv: np.ndarray) -> CropStats:
    """Counts of one person crop (H, W, 3) uint8."""
    iuv = np.asarray(iuv)
    if iuv.ndim != 3 or iuv.shape[2] != 3 or iuv.dtype != np.uint8:
        raise ValueError(f"measure_crop: expected (H, W, 3) uint8 IUV, found {iuv.dtype} {iuv.shape}")
    labels = iuv[..., 0]
    fg = labels > 0
    area = np.bincount(labels.reshape(-1), minlength=NUM_LABELS)[:NUM_LABELS].astype(np.int64)
    rough: dict[int, float] = {}
    levels: dict[int, int] = {}
    stray = 0
    u = iuv[..., 1]
    for p in np.flatnonzero(area[1:]) + 1:
        mask = labels == p
        if area[p] >= ROUGH_MIN_PX:
            r = part_roughness(mask)
            if r is not None:
                rough[int(p)] = r
            levels[int(p)] = len(np.unique(u[mask]))
        n, _, cc, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
        if n > 2:
            stray += int(area[p] - cc[1:, cv2.CC_STAT_AREA].max())
    k = np.ones((3, 3), np.uint8)
    interior = fg & (cv2.erode(labels, k) == cv2.dilate(labels, k))
    lap = np.stack([np.abs(cv2.Laplacian(iuv[..., c].astype(np.float32), cv2.CV_32F, ksize=1))[interior] for c in (1, 2)])
    return CropStats(int(fg.sum()), area, rough, lap.sum(1).astype(np.float64), int(interior.sum()), stray,
                     label_contacts(labels), _enclosed(fg), levels)  # fmt: skip


def _cross_share(contacts: np.ndarray) -> float:
    same = cross = 0
    for pair in _PAIRS:
        for side in pair:
            up, low = _LIMBS[side]
            other = _LIMBS[pair[1] if side == pair[0] else pair[0]][1]
            same += int(contacts[np.ix_(up, low)].sum())
            cross += int(contacts[np.ix_(up, other)].sum())
    return cross / max(same + cross, 1)


def summarize(crops: list[CropStats]) -> dict[str, Any]:
    """Figures of a set of person crops: the scalars of the module docstring, plus
    ``area_share`` (8,) per AREA_GROUPS region and ``roughness_part`` {part: median}."""
    if not crops:
        raise ValueError("summarize: no person crops")
    px = np.array([c.pixels for c in crops], np.float64)
    part_share = np.mean([c.area / max(c.pixels, 1) for c in crops], axis=0)
    share = np.array([part_share[list(g)].sum() for g in AREA_GROUPS.values()])
    rough = [v for c in crops for v in c.roughness.values()]
    per_part = {p: float(np.median([c.roughness[p] for c in crops if p in c.roughness]))
                for p in range(1, NUM_LABELS) if any(p in c.roughness for c in crops)}  # fmt: skip
    small = np.array([[c.area[p] < MISSING_SHARE * c.pixels for p in SMALL_PARTS] for c in crops])
    lap = np.sum([c.lap_sum for c in crops], axis=0) / max(sum(c.interior for c in crops), 1)
    return {
        "people": len(crops),
        "pixels": float(px.mean()),
        "roughness": float(np.median(rough)) if rough else float("nan"),
        "roughness_part": per_part,
        "area_share": share,
        "uv_hf_u": float(lap[0]),
        "uv_hf_v": float(lap[1]),
        "missing_small": float(small.mean()),
        "stray_share": float(sum(c.stray for c in crops) / px.sum()),
        "lr_cross": _cross_share(np.sum([c.contacts for c in crops], axis=0)),
        "hole_share": float(sum(c.holes for c in crops) / px.sum()),
        "u_levels": float(np.median([v for c in crops for v in c.u_levels.values()] or [0])),
    }


def measure_set(iuvs: list[np.ndarray] | np.ndarray) -> dict[str, Any]:
    """``summarize`` of every crop of ``iuvs`` that holds a person."""
    return summarize([measure_crop(f) for f in iuvs if (np.asarray(f)[..., 0] > 0).any()])


# scalar rows of the comparison table: key, label, format
ROWS = (
    ("roughness", "border roughness (perimeter / smoothed perimeter, median part)", "{:.3f}"),
    ("area_l1", "area shares of 8 body regions: L1 distance to the real ones", "{:.3f}"),
    ("uv_hf_u", "U high-frequency energy (mean abs Laplacian, 0..255)", "{:.2f}"),
    ("uv_hf_v", "V high-frequency energy (mean abs Laplacian, 0..255)", "{:.2f}"),
    ("missing_small", "small parts missing (hands, feet, head halves)", "{:.3f}"),
    ("stray_share", "stray pixels (outside their part's largest component)", "{:.4f}"),
    ("lr_cross", "left/right crossings of upper-lower limb contacts", "{:.3f}"),
    ("hole_share", "enclosed holes (share of the person's pixels)", "{:.4f}"),
    ("u_levels", "distinct U values per part (median)", "{:.0f}"),
)


def compare(columns: dict[str, dict[str, Any]], reference: str = "real") -> dict[str, dict[str, float]]:
    """Scalar rows per column; ``area_l1`` is each column's L1 distance of area shares to ``reference``."""
    ref = columns[reference]["area_share"]
    out = {}
    for name, s in columns.items():
        row = {k: float(s[k]) for k, _, _ in ROWS if k in s}
        row["area_l1"] = float(np.abs(np.asarray(s["area_share"]) - ref).sum())
        row["people"] = float(s["people"])
        out[name] = row
    return out


def closer(table: dict[str, dict[str, float]], key: str, ref: str = "real", clean: str = "clean",
           corrupted: str = "corrupted") -> bool:  # fmt: skip
    """Whether the corrupted figure of ``key`` is closer to the reference than the clean one."""
    r = table[ref][key]
    return abs(table[corrupted][key] - r) < abs(table[clean][key] - r)


def format_table(table: dict[str, dict[str, float]]) -> str:
    """A Markdown table: one row per statistic, one column per set, and with sets real, clean
    and corrupted a last column saying whether the corrupted figure is the closer to real."""
    names = list(table)
    judge = {"real", "clean", "corrupted"} <= set(names)
    extra = " closer to real |" if judge else ""
    lines = ["| statistic | " + " | ".join(names) + " |" + extra, "|---|" + "---:|" * len(names) + ("---|" if judge else "")]
    lines.append("| person crops | " + " | ".join(f"{table[n]['people']:.0f}" for n in names) + " |" + (" |" if judge else ""))
    for key, label, fmt in ROWS:
        cells = " | ".join(fmt.format(table[n][key]) for n in names)
        verdict = f" {'yes' if closer(table, key) else 'no'} |" if judge else ""
        lines.append(f"| {label} | {cells} |{verdict}")
    return "\n".join(lines)
