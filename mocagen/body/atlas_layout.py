"""DensePose's chart layout, part by part, laid onto the template's conformal charts.

DensePose's (U, V) are not ours to copy (its charts live on a body model we cannot ship),
but what they mean is measured on its own images (``mocagen.qa.chart_stats``, reference
in ``mocagen/qa/chart_reference.json``) and seen in its texture atlas:

- torso, legs, arms, feet: U runs along the part, V around it;
- hands and head halves: V runs along (up the head, out to the fingertips), U around;
- the direction of the along coordinate and the side the around coordinate starts on
  depend on the part (``LAYOUT``);
- both coordinates span the chart (about 0.05..0.95), not only the longer one;
- the head charts hold the face on the front side (U high on the right half 23, low on
  the left half 24), the torso charts the neck at U = 0 and the person's right at V high;
- a hand chart is an opened glove: palm and back side by side, joined along the little
  finger's edge at U = 0.5, the thumb's edge at U = 0 and U = 1, fingers up (V = 1); the
  palm on U < 0.5 for the left hand and on U > 0.5 for the right hand.

Every chart is made from the part's conformal chart (V along the part, ``atlas._chart``)
by a signed swap of the axes and a scale per axis (``orient_chart``); hands are laid out
by projection onto the hand's plane (``glove_chart``). Right charts are therefore not
mirror copies of the left ones; ``uv_flip_table`` derives, from the mirror faces, the
per-part affine map a horizontal flip applies to (U, V).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mocagen.body.atlas_parts import JOINT_INDEX, NUM_PARTS, PART_FLIP, part_axis

ATLAS_VERSION = 2


@dataclass(frozen=True)
class PartLayout:
    """along: 'U' or 'V'; along_sign: +1 when it grows away from the anchor part (see
    chart_stats); across_sign: sign of the around coordinate's correlation with the 3D
    direction bone x outward (``across_direction``), 0 where it is set otherwise."""

    along: str
    along_sign: int
    across_sign: int


# Measured on DensePose's real estimate (chart_reference.json, "real"): along coordinate
# and direction per part, and the sign of 'across' (image axis turned +90 degrees), which
# for a part seen from its own side is the 3D direction bone x outward normal.
LAYOUT: dict[int, PartLayout] = {
    1: PartLayout("U", +1, -1), 2: PartLayout("U", +1, +1),
    3: PartLayout("V", +1, 0), 4: PartLayout("V", +1, 0),
    5: PartLayout("U", +1, 0), 6: PartLayout("U", -1, 0),
    7: PartLayout("U", +1, -1), 8: PartLayout("U", +1, +1), 9: PartLayout("U", -1, -1), 10: PartLayout("U", -1, +1),
    11: PartLayout("U", -1, -1), 12: PartLayout("U", -1, +1), 13: PartLayout("U", +1, +1), 14: PartLayout("U", +1, -1),
    15: PartLayout("U", +1, -1), 16: PartLayout("U", +1, +1), 17: PartLayout("U", +1, +1), 18: PartLayout("U", +1, -1),
    19: PartLayout("U", -1, +1), 20: PartLayout("U", -1, -1), 21: PartLayout("U", +1, +1), 22: PartLayout("U", +1, -1),
    23: PartLayout("V", +1, +1), 24: PartLayout("V", +1, +1),
}  # fmt: skip
MARGIN = 0.04  # charts span [MARGIN, 1 - MARGIN] in both coordinates
HAND_PARTS = (3, 4)
TORSO_PARTS = (1, 2)


def part_direction(part: int, joints: np.ndarray) -> np.ndarray:
    """(3,) unit direction along a part, away from its anchor (chart_stats.ANCHOR): proximal
    to distal on limbs, hands and feet, up the head, down the torso (from the neck)."""
    a, b = (joints[JOINT_INDEX[j]] for j in part_axis(part))
    d = (b - a) / np.linalg.norm(b - a)
    return -d if part in TORSO_PARTS else d


def outward(part: int) -> np.ndarray:
    """(3,) the side a part is seen from: +Z front, -Z back, -X right head half, +X left."""
    from mocagen.body.atlas_parts import PART_NAMES

    name = PART_NAMES[part]
    if part in (23, 24):
        return np.array([-1.0, 0.0, 0.0]) if "right" in name else np.array([1.0, 0.0, 0.0])
    return np.array([0.0, 0.0, -1.0]) if "back" in name else np.array([0.0, 0.0, 1.0])


def across_direction(part: int, joints: np.ndarray) -> np.ndarray:
    """(3,) direction across the part that the image axis turned +90 degrees (x right,
    y down) shows when the part is seen from its own side: bone x outward."""
    c = np.cross(part_direction(part, joints), outward(part))
    return c / max(float(np.linalg.norm(c)), 1e-12)


def _span(x: np.ndarray, centre: float | None = None) -> np.ndarray:
    """Scale x (N,) into [MARGIN, 1 - MARGIN]; a given centre lands on 0.5 exactly."""
    lo, hi = float(x.min()), float(x.max())
    if centre is not None:
        half = max(abs(hi - centre), abs(lo - centre))
        lo, hi = centre - half, centre + half
    return MARGIN + (x - lo) * (1.0 - 2.0 * MARGIN) / max(hi - lo, 1e-12)


def orient_chart(
    part: int, corner_uv: np.ndarray, corner_xyz: np.ndarray, joints: np.ndarray, symmetric: bool
) -> np.ndarray:
    """DensePose's layout of one conformal chart (corner_uv (Fp, 3, 2), V along the part
    growing distally, as atlas._chart gives it; corner_xyz (Fp, 3, 3) rest positions).

    The along coordinate takes V (reversed where LAYOUT says so), the around coordinate
    U, signed so that it correlates with across_direction as LAYOUT says; each spans
    [MARGIN, 1 - MARGIN]. ``symmetric``: the chart is symmetric about U = 0.5 (torso),
    which the around coordinate keeps."""
    lay = LAYOUT[part]
    uv = corner_uv.reshape(-1, 2).astype(np.float64)
    xyz = corner_xyz.reshape(-1, 3)
    along = uv[:, 1] if np.corrcoef(uv[:, 1], xyz @ part_direction(part, joints))[0, 1] >= 0 else -uv[:, 1]
    along = along * lay.along_sign
    around = uv[:, 0] - 0.5
    if lay.across_sign:
        side = np.corrcoef(around, xyz @ across_direction(part, joints))[0, 1]
        around = around * (lay.across_sign if side >= 0 else -lay.across_sign)
    a = _span(along)
    c = _span(around, 0.0 if symmetric else None)
    out = np.stack([a, c], 1) if lay.along == "U" else np.stack([c, a], 1)
    return out.reshape(corner_uv.shape)


def glove_chart(part: int, vertices: np.ndarray, faces: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """(Fp, 3, 2) chart of a hand, an opened glove: projection onto the hand's plane, the
    palm on one half of U and the back on the other, joined along the little finger's
    edge at U = 0.5; V from the wrist (0) to the fingertips (1).

    Args: vertices (V, 3) rest; faces (Fp, 3) of the hand; joints (58, 3) rest joints."""
    side = "left" if part == 4 else "right"
    j = {n: joints[JOINT_INDEX[f"{side}_{n}"]] for n in ("wrist", "middle3", "index1", "pinky1")}
    b = (j["middle3"] - j["wrist"]) / np.linalg.norm(j["middle3"] - j["wrist"])
    lat = j["index1"] - j["pinky1"]
    lat = lat - (lat @ b) * b
    lat /= np.linalg.norm(lat)  # towards the thumb
    palm_normal = np.cross(b, lat) if side == "left" else np.cross(lat, b)
    p = vertices[faces].astype(np.float64)  # (Fp, 3, 3)
    normal = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    palm = normal @ palm_normal >= 0  # (Fp,)
    rel = p - j["wrist"]
    v = _span((rel @ b).ravel()).reshape(p.shape[:2])
    t = rel @ lat
    t = (t - t.min()) / max(float(t.max() - t.min()), 1e-12)  # 0 little finger's edge .. 1 thumb's
    half = 0.5 - MARGIN
    u_left = np.where(palm[:, None], 0.5 - half * t, 0.5 + half * t)  # left hand: palm on U < 0.5
    u = u_left if side == "left" else 1.0 - u_left
    return np.stack([u, v], -1)


def uv_flip_table(
    faces: np.ndarray, face_parts: np.ndarray, corner_uv: np.ndarray, vertex_flip: np.ndarray,
    use: np.ndarray | None = None,
) -> np.ndarray:
    """(25, 2, 3) float64 per-part affine map of a horizontal flip: the (U, V) a mirror
    image shows at a point of part p is ``table[p] @ (U, V, 1)``, (U, V) being those of
    the mirror point, on part PART_FLIP[p].

    Fitted by least squares from every corner of the faces in ``use`` (F,) bool (default
    all) to its mirror corner, then rounded to the axis swaps and reflections (entries
    -1, 0, 1) the layout is made of; row 0 (background) is the identity. Raises ValueError
    when a part's mirror is not such a map."""
    from mocagen.body.atlas_parts import mirror_corners

    mirror, corner = mirror_corners(faces, vertex_flip)
    use = np.ones(len(faces), bool) if use is None else use
    table = np.zeros((NUM_PARTS + 1, 2, 3))
    table[0, :, :2] = np.eye(2)
    for p in range(1, NUM_PARTS + 1):
        m = (face_parts == p) & (mirror >= 0) & use
        src = corner_uv[mirror[m][:, None], corner[m]].reshape(-1, 2).astype(np.float64)
        dst = corner_uv[m].reshape(-1, 2).astype(np.float64)
        fit = np.linalg.lstsq(np.column_stack([src, np.ones(len(src))]), dst, rcond=None)[0].T  # (2, 3)
        snapped = np.round(fit)
        if not m.any() or np.abs(fit - snapped).max() > 1e-3 or (face_parts[mirror[m]] != PART_FLIP[p]).any():
            raise ValueError(f"atlas: part {p}: its mirror image is not an axis flip of part {PART_FLIP[p]}'s chart "
                             f"(least-squares map {fit.round(3).tolist()})")  # fmt: skip
        table[p] = snapped + 0.0  # no negative zeros in the stored table
    return table


def v1_uv_flip() -> np.ndarray:
    """(25, 2, 3) the flip of atlas version 1: right charts mirror copies of the left,
    torso U -> 1 - U."""
    table = np.zeros((NUM_PARTS + 1, 2, 3))
    table[:, :, :2] = np.eye(2)
    table[list(TORSO_PARTS), 0] = [-1.0, 0.0, 1.0]
    return table


def apply_uv_flip(uv: np.ndarray, parts: np.ndarray, table: np.ndarray) -> np.ndarray:
    """(U, V) of the mirror point: uv (N, ..., 2) float of the mirror points, parts (N,)
    or (N, ...) the part each output point lies on -> (N, ..., 2) float64."""
    uv = np.asarray(uv, np.float64)
    parts = np.asarray(parts).astype(np.int64)
    m = table[parts.reshape(parts.shape + (1,) * (uv.ndim - 1 - parts.ndim))]  # (..., 2, 3)
    return np.einsum("...ij,...j->...i", m[..., :2], uv) + m[..., 2]
