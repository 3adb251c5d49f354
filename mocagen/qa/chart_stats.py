"""Along-axis statistics of IUV images: what U and V mean on each part.

For every part of every person in an IUV image: the image axis along the part, oriented
away from where it touches its anchor part (the parent: torso -> upper limb -> lower
limb -> hand/foot, torso -> head; the torso's anchor is the head, so its axis runs from
the neck down), and the correlation of U and of V with the position along that axis.
The coordinate with the larger |corr| is the part's along coordinate, its sign the
direction; the other runs around the part, and its correlation with the image
coordinate across the axis (the axis turned +90 degrees, x right, y down) says on
which side of the part it starts. Ranges are 2nd-98th percentiles.

The same code measures DensePose's own files and built frames, so the two can be set
side by side (``compare_to_reference``); ``REFERENCE`` holds the figures measured on
DensePose's real estimate and exact synthetic example (numbers only, see
``chart_reference.json``).

Shapes: iuv (H, W, 3) uint8 (I, U*255, V*255); instances (H, W) int (0 = background).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

NUM_PARTS = 24
# part -> anchor parts (DensePose numbering, mocagen.body.atlas); the axis runs away from them
ANCHOR: dict[int, tuple[int, ...]] = {
    1: (23, 24), 2: (23, 24), 23: (1, 2), 24: (1, 2),
    7: (1, 2), 9: (1, 2), 8: (1, 2), 10: (1, 2),
    11: (7, 9), 13: (7, 9), 12: (8, 10), 14: (8, 10), 6: (11, 13), 5: (12, 14),
    15: (1, 2), 17: (1, 2), 16: (1, 2), 18: (1, 2),
    19: (15, 17), 21: (15, 17), 20: (16, 18), 22: (16, 18), 4: (19, 21), 3: (20, 22),
}  # fmt: skip
MIN_PIXELS = 40  # parts of a person smaller than this are left out
CONTACT_PX = 2  # a part pixel touches its anchor within this many pixels


@dataclass(frozen=True)
class PartStats:
    """One part of one person: pixels, corr(U|V, along), corr(U|V, across), ranges."""

    part: int
    pixels: int
    corr_u: float
    corr_v: float
    across_u: float
    across_v: float
    u_range: tuple[float, float]
    v_range: tuple[float, float]

    @property
    def along(self) -> str:
        """'U' or 'V': the chart coordinate that runs along the part."""
        return "U" if abs(self.corr_u) >= abs(self.corr_v) else "V"


def _contact(mask: np.ndarray, anchor: np.ndarray) -> np.ndarray:
    """Pixels of ``mask`` within CONTACT_PX of ``anchor`` (both (H, W) bool)."""
    import cv2

    k = np.ones((2 * CONTACT_PX + 1, 2 * CONTACT_PX + 1), np.uint8)
    return mask & (cv2.dilate(anchor.astype(np.uint8), k) > 0)


def _corr(a: np.ndarray, b: np.ndarray) -> float:
    if a.std() < 1e-9 or b.std() < 1e-9:
        return 0.0
    return float(np.corrcoef(a, b)[0, 1])


def _axis(mask: np.ndarray, anchor: np.ndarray) -> np.ndarray | None:
    """Unit image direction (x, y) along the part, away from its anchor; None without one."""
    ys, xs = np.nonzero(mask)
    pts = np.stack([xs, ys], 1).astype(np.float64)
    centre = pts.mean(0)
    touch = _contact(mask, anchor)
    if touch.sum() >= 3:
        ty, tx = np.nonzero(touch)
        start = np.array([tx.mean(), ty.mean()])
    elif anchor.any():
        ay, ax = np.nonzero(anchor)
        start = np.array([ax.mean(), ay.mean()])
    else:
        return None
    # Principal axis of the part, oriented away from the contact.
    _, _, vt = np.linalg.svd(pts - centre, full_matrices=False)
    d = vt[0]
    away = centre - start
    if np.linalg.norm(away) > 1e-9 and abs(d @ away) < 0.5 * np.linalg.norm(away):
        d = away / np.linalg.norm(away)  # short, wide parts (hands, feet): from contact to centre
    return d if d @ away >= 0 else -d


def part_stats(iuv: np.ndarray, person: np.ndarray, part: int) -> PartStats | None:
    """Along-axis statistics of one part of one person (``person`` (H, W) bool)."""
    labels = iuv[..., 0]
    mask = person & (labels == part)
    if mask.sum() < MIN_PIXELS:
        return None
    d = _axis(mask, person & np.isin(labels, ANCHOR[part]))
    if d is None:
        return None
    ys, xs = np.nonzero(mask)
    along = xs * d[0] + ys * d[1]
    across = xs * -d[1] + ys * d[0]
    u = iuv[..., 1][mask].astype(np.float64) / 255.0
    v = iuv[..., 2][mask].astype(np.float64) / 255.0
    pct = (2, 98)
    return PartStats(
        part, int(mask.sum()), _corr(u, along), _corr(v, along), _corr(u, across), _corr(v, across),
        tuple(float(x) for x in np.percentile(u, pct)), tuple(float(x) for x in np.percentile(v, pct)),  # type: ignore[arg-type]
    )  # fmt: skip


def image_stats(iuv: np.ndarray, instances: np.ndarray | None = None) -> list[PartStats]:
    """Statistics of every part of every person of one IUV image (no instances: one person)."""
    iuv = np.asarray(iuv)
    if iuv.ndim != 3 or iuv.shape[-1] != 3:
        raise ValueError(f"image_stats: expected (H, W, 3) IUV, found {iuv.shape}")
    people = (iuv[..., 0] > 0).astype(np.int64) if instances is None else np.asarray(instances)
    out = []
    for who in np.unique(people[people > 0]):
        person = (people == who) & (iuv[..., 0] > 0)
        for p in range(1, NUM_PARTS + 1):
            s = part_stats(iuv, person, p)
            if s is not None:
                out.append(s)
    return out


def summarize(stats: list[PartStats]) -> dict[int, dict[str, Any]]:
    """Median figures per part over people: {part: {n, along, corr_u, corr_v, across, u_range, v_range}}.

    ``along`` is the coordinate with the larger median |corr|; ``across`` is the median
    correlation of the other coordinate with the image coordinate across the part."""
    out: dict[int, dict[str, Any]] = {}
    for p in range(1, NUM_PARTS + 1):
        mine = [s for s in stats if s.part == p]
        if not mine:
            continue
        cu = float(np.median([s.corr_u for s in mine]))
        cv = float(np.median([s.corr_v for s in mine]))
        along = "U" if abs(cu) >= abs(cv) else "V"
        across = float(np.median([s.across_v if along == "U" else s.across_u for s in mine]))
        out[p] = {
            "n": len(mine), "along": along, "corr_u": round(cu, 3), "corr_v": round(cv, 3),
            "across": round(across, 3),
            "u_range": [round(float(np.median([s.u_range[k] for s in mine])), 3) for k in (0, 1)],
            "v_range": [round(float(np.median([s.v_range[k] for s in mine])), 3) for k in (0, 1)],
        }  # fmt: skip
    return out


REFERENCE_PATH = Path(__file__).with_name("chart_reference.json")
DENSEPOSE_FILES = {"real": ("demo_im_IUV.png", "demo_im_INDS.png"), "synth": ("synth_UV_example.png", None)}


def measure_densepose(folder: str | Path) -> dict[str, dict[int, dict[str, Any]]]:
    """Summaries of DensePose's real estimate (split into people by its INDS image) and of
    its exact synthetic example, read from ``folder`` (../shared/data/densepose)."""
    import cv2

    from mocagen.images import read_image

    folder = Path(folder)
    out = {}
    for source, (iuv_name, inds_name) in DENSEPOSE_FILES.items():
        iuv = read_image(folder / iuv_name, cv2.IMREAD_COLOR)
        inds = read_image(folder / inds_name, cv2.IMREAD_UNCHANGED) if inds_name else None
        out[source] = summarize(image_stats(iuv, inds))
    return out


def load_reference(path: Path = REFERENCE_PATH) -> dict[str, dict[int, dict[str, Any]]]:
    """The committed reference figures: {source: {part: summary row}}."""
    raw = json.loads(Path(path).read_text())
    return {src: {int(p): row for p, row in rows.items()} for src, rows in raw["sources"].items()}


def along_sign(row: dict[str, Any]) -> int:
    """+1 when the along coordinate grows away from the anchor, -1 when it shrinks."""
    return 1 if row["corr_u" if row["along"] == "U" else "corr_v"] >= 0 else -1


MIN_ALONG_CORR = 0.5  # built frames: |corr| of the along coordinate at least this
MIN_ACROSS = 0.5  # the side a coordinate starts on is compared where the reference's |across| >= this
RANGE_TOL = 0.25  # built ranges: each end within this of the reference's


def consensus(reference: dict[str, dict[int, dict[str, Any]]]) -> dict[int, dict[str, Any]]:
    """One reference row per part: along coordinate, direction and across sign from the
    real estimate (several people); ranges from the exact synthetic example where it shows
    the part with the same along coordinate (its ranges carry no estimation noise), else
    from the real estimate; ``around_range`` the real estimate's range around the part."""
    real, synth = reference["real"], reference.get("synth", {})
    out = {}
    for p, r in real.items():
        row = dict(r)
        row["around_range"] = r["v_range" if r["along"] == "U" else "u_range"]
        s = synth.get(p)
        if s is not None and s["along"] == r["along"] and along_sign(s) == along_sign(r):
            row["u_range"], row["v_range"], row["range_source"] = s["u_range"], s["v_range"], "synth"
        else:
            row["range_source"] = "real"
        out[p] = row
    return out


def compare_to_reference(built: dict[int, dict[str, Any]], reference: dict[int, dict[str, Any]]) -> list[str]:
    """One line per part that disagrees with the reference (``consensus``): the along
    coordinate, its direction, |corr| at least MIN_ALONG_CORR, the side the other
    coordinate starts on (where the reference's |across| >= MIN_ACROSS), the along range
    (both ends within RANGE_TOL) and the around range (it holds the middle of the real
    estimate's, which depends less on one view than the synthetic example's). Parts
    absent from either side are not compared."""
    bad = []
    for p in sorted(set(built) & set(reference)):
        b, r = built[p], reference[p]
        key = "corr_u" if r["along"] == "U" else "corr_v"
        if b["along"] != r["along"] or along_sign(b) != along_sign(r) or abs(b[key]) < MIN_ALONG_CORR:
            bad.append(f"part {p}: {r['along']} along with corr {r[key]:+.2f} in the reference, "
                       f"built frames have {b['along']} along (corr U {b['corr_u']:+.2f}, V {b['corr_v']:+.2f})")  # fmt: skip
            continue
        if abs(r["across"]) >= MIN_ACROSS and np.sign(b["across"]) != np.sign(r["across"]):
            bad.append(f"part {p}: {'V' if r['along'] == 'U' else 'U'} across the part: corr {b['across']:+.2f} "
                       f"with the image axis across it, reference {r['across']:+.2f}")  # fmt: skip
        own, other = ("u_range", "v_range") if r["along"] == "U" else ("v_range", "u_range")
        gap = max(abs(b[own][0] - r[own][0]), abs(b[own][1] - r[own][1]))
        if gap > RANGE_TOL:
            bad.append(f"part {p}: {r['along']} covers {b[own][0]:.2f}..{b[own][1]:.2f} along the part, "
                       f"reference {r[own][0]:.2f}..{r[own][1]:.2f} (tolerance {RANGE_TOL})")  # fmt: skip
        mid = 0.5 * (r["around_range"][0] + r["around_range"][1])
        if not b[other][0] <= mid <= b[other][1]:
            bad.append(f"part {p}: around the part {b[other][0]:.2f}..{b[other][1]:.2f} misses the middle "
                       f"{mid:.2f} of the real estimate's {r['around_range'][0]:.2f}..{r['around_range'][1]:.2f}")  # fmt: skip
    return bad


def format_table(columns: dict[str, dict[int, dict[str, Any]]]) -> str:
    """A Markdown table: one row per part, per source 'U+0.98 (V 0.05-0.95)' style cells."""
    from mocagen.body.atlas_parts import PART_NAMES

    head = "| I | part | " + " | ".join(columns) + " |"
    lines = [head, "|---|---|" + "---|" * len(columns)]
    for p in range(1, NUM_PARTS + 1):
        cells = []
        for rows in columns.values():
            r = rows.get(p)
            if r is None:
                cells.append("-")
                continue
            key = "corr_u" if r["along"] == "U" else "corr_v"
            other = "v_range" if r["along"] == "U" else "u_range"
            own = "u_range" if r["along"] == "U" else "v_range"
            cells.append(f"{r['along']} {r[key]:+.2f} ({r[own][0]:.2f}-{r[own][1]:.2f}); "
                         f"{'V' if r['along'] == 'U' else 'U'} {r[other][0]:.2f}-{r[other][1]:.2f}, across {r['across']:+.2f}")  # fmt: skip
        lines.append(f"| {p} | {PART_NAMES[p]} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
