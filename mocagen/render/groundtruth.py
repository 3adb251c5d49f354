"""Ground truth derived from, and checked against, the rendered pixels.

Every stored field is checked against the pixels it describes (SURREAL shipped
vertically flipped 2D joints and mirrored videos that nobody checked):

* ``joint_visibility``: a joint is visible when it projects inside the image onto the
  body and the first surface at its pixel is at most its depth tolerance in front of it.
* ``check_joints_on_parts``: visible joints land inside the silhouette on a part the
  joint belongs to (``joint_part_sets``).
* ``check_surface_reprojection``: the surface point given by face_id + barycentrics
  projects back to its own pixel centre (<= 0.5 px) at the stored depth.
* ``check_visibility``: stored visibility flags equal those recomputed from depth.

Checks return a CheckResult (never raise); the dataset validator decides what fails.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from mocagen.geometry.projection import project


@dataclass(frozen=True)
class CheckResult:
    """Outcome of one consistency check on one frame.

    Attributes:
        name: check name.
        passed: whether it met its threshold.
        checked: number of items (joints, pixels) checked.
        failed: number of items that failed.
        worst: the largest error seen (px, m, or a fraction, see message).
        message: one line for a report.
    """

    name: str
    passed: bool
    checked: int
    failed: int
    worst: float
    message: str


def _pixel_index(joints2d: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nearest pixel (row, col) of each (J, 2) point and whether it is inside the image."""
    col = np.rint(np.asarray(joints2d, np.float64)[:, 0])
    row = np.rint(np.asarray(joints2d, np.float64)[:, 1])
    inside = np.isfinite(col) & np.isfinite(row) & (col >= 0) & (col < width) & (row >= 0) & (row < height)
    return np.where(inside, row, 0).astype(np.int64), np.where(inside, col, 0).astype(np.int64), inside


_TOLERANCE_CACHE: dict[tuple, np.ndarray] = {}


def _directions(n: int = 96) -> np.ndarray:
    """(n, 3) float64 unit vectors spread evenly over the sphere (Fibonacci lattice)."""
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    phi = np.pi * (1 + 5**0.5) * k
    r = np.sqrt(1 - z**2)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def joint_depth_tolerance(
    rest_vertices: np.ndarray, rest_joints: np.ndarray, percentile: float = 85.0,
    cone_deg: float = 15.0, reach_m: float = 0.35, stride: int = 2,
) -> np.ndarray:  # fmt: skip
    """(J,) float64 metres: how far in front of a joint its own body surface may lie.

    For each of 96 directions the distance from the joint to the nearest rest vertex
    (every ``stride``-th) within ``cone_deg`` of it (about where a ray from the joint leaves the body; none
    within ``reach_m``: 0) is measured; the tolerance is their ``percentile`` + 2 cm,
    clipped to [3 cm, 30 cm]. A joint is then visible (joint_visibility) when the first
    surface at its pixel is no further in front of it than that: its own flesh, not a
    limb or another body part passing in front.
    """
    verts = np.ascontiguousarray(rest_vertices, np.float32)[::stride]
    joints = np.ascontiguousarray(rest_joints, np.float32)
    key = (hashlib.sha1(verts.tobytes() + joints.tobytes()).hexdigest(), percentile, cone_deg, reach_m, stride)
    if key in _TOLERANCE_CACHE:
        return _TOLERANCE_CACHE[key].copy()
    tree = cKDTree(verts)
    dirs = _directions().astype(np.float32)
    cos_cone = np.cos(np.radians(cone_deg))
    out = np.empty(len(joints))
    for j, near in enumerate(tree.query_ball_point(joints, reach_m)):
        if not near:
            out[j] = 0.0
            continue
        vec = verts[near] - joints[j]
        dist = np.linalg.norm(vec, axis=1)
        in_cone = (vec / np.maximum(dist, 1e-9)[:, None]) @ dirs.T >= cos_cone  # (n, 96)
        exit_m = np.where(in_cone, dist[:, None], np.inf).min(axis=0)
        out[j] = np.percentile(np.where(np.isfinite(exit_m), exit_m, 0.0), percentile)
    tol = np.clip(out + 0.02, 0.03, 0.30)
    if len(_TOLERANCE_CACHE) >= 256:  # identities repeat across clips: keep the recent ones
        _TOLERANCE_CACHE.pop(next(iter(_TOLERANCE_CACHE)))
    _TOLERANCE_CACHE[key] = tol
    return tol.copy()


def joint_visibility(
    joints2d: np.ndarray, joints_depth: np.ndarray, depth: np.ndarray, tolerance_m: float | np.ndarray = 0.1
) -> np.ndarray:
    """Visibility of each joint from the rendered depth.

    The surface at a joint is the rendered depth at its nearest pixel or, when that pixel
    is background (a joint on the silhouette, e.g. the top of the head), the nearest
    foreground depth of its 3 x 3 neighbourhood.

    Args:
        joints2d: (J, 2) crop pixel coordinates; joints_depth (J,) camera z in metres.
        depth: (H, W) float32 camera z of the rendered frame (0 = background).
        tolerance_m: scalar or (J,) (see joint_depth_tolerance).
        (T frames at once: joints2d (T, J, 2), joints_depth (T, J), depth (T, H, W).)
    Returns:
        (J,) bool, or (T, J).
    """
    depth = np.asarray(depth)
    one = depth.ndim == 2
    D = depth[None] if one else depth
    T, H, W = D.shape
    P = np.asarray(joints2d, np.float64).reshape(T, -1, 2)
    J = P.shape[1]
    row, col, inside = _pixel_index(P.reshape(-1, 2), W, H)
    row, col, inside = row.reshape(T, J), col.reshape(T, J), inside.reshape(T, J)
    d = np.arange(-1, 2)
    rows = np.clip(row[..., None, None] + d[:, None], 0, H - 1)
    cols = np.clip(col[..., None, None] + d[None, :], 0, W - 1)
    win = D[np.arange(T)[:, None, None, None], rows, cols].reshape(T, J, 9)  # centre: index 4
    nearest_fg = np.where(win > 0, win, np.inf).min(axis=-1)
    surface = win[..., 4].astype(np.float64)
    surface = np.where(surface > 0, surface, np.where(np.isfinite(nearest_fg), nearest_fg, 0.0))
    gap = np.asarray(joints_depth, np.float64).reshape(T, J) - surface
    vis = inside & (surface > 0) & (gap <= np.broadcast_to(tolerance_m, gap.shape))
    return vis[0] if one else vis


def joint_part_sets(skin_indices: np.ndarray, skin_weights: np.ndarray, faces: np.ndarray,
                    face_parts: np.ndarray, parents: np.ndarray) -> list[frozenset[int]]:  # fmt: skip
    """Parts each joint may land on: parts of faces with a vertex dominantly skinned to
    the joint or to its parent (a joint sits where its parent's segment meets its own).

    Args:
        skin_indices, skin_weights: (V, K) top-K skinning (Template fields).
        faces: (F, 3); face_parts: (F,) 1..24; parents: (J,) int, -1 for the root.
    Returns:
        J frozensets of part indices (empty for a joint that owns no vertex on either side).
    """
    J = len(parents)
    dominant = np.asarray(skin_indices)[np.arange(len(skin_indices)), np.argmax(skin_weights, axis=1)]
    owners = dominant[np.asarray(faces)]  # (F, 3)
    own: list[set[int]] = [set() for _ in range(J)]
    for c in range(3):
        for j, p in set(zip(owners[:, c].tolist(), np.asarray(face_parts).tolist(), strict=True)):
            own[j].add(int(p))
    out = []
    for j in range(J):
        s = set(own[j])
        if parents[j] >= 0:
            s |= own[int(parents[j])]
        out.append(frozenset(s))
    return out


def check_joints_on_parts(
    index: np.ndarray, joints2d: np.ndarray, visible: np.ndarray, part_sets: list[frozenset[int]],
    radius_px: int = 1, min_fraction: float = 0.95, skip: tuple[int, ...] = (0,),
) -> CheckResult:  # fmt: skip
    """Visible joints land on the silhouette, on one of their parts, within ``radius_px``.

    Args:
        I: (H, W) part index (or (H, W, 3) IUV); joints2d (J, 2) crop pixels; visible (J,) bool.
        part_sets: per joint allowed parts (joint_part_sets); empty sets are not checked.
        skip: joints never checked (0 = root, on the ground under the pelvis).
    """
    index = np.asarray(index)
    index = index[..., 0] if index.ndim == 3 else index
    H, W = index.shape
    row, col, inside = _pixel_index(joints2d, W, H)
    todo = [j for j in np.flatnonzero(np.asarray(visible, bool)) if j not in skip and part_sets[j]]
    bad = []
    for j in todo:
        r0, c0 = row[j], col[j]
        win = index[max(r0 - radius_px, 0) : r0 + radius_px + 1, max(c0 - radius_px, 0) : c0 + radius_px + 1]
        if not inside[j] or not set(np.unique(win).tolist()) & part_sets[j]:
            bad.append(int(j))
    n = len(todo)
    frac = 1.0 - len(bad) / n if n else 1.0
    return CheckResult(
        "joints_on_parts", frac >= min_fraction, n, len(bad), 1.0 - frac,
        f"{n - len(bad)}/{n} visible joints on an expected part (need {min_fraction:.0%}); off: {bad[:8]}",
    )  # fmt: skip


def check_surface_reprojection(
    face_id: np.ndarray, barycentric: np.ndarray, vertices: np.ndarray, faces: np.ndarray,
    K: np.ndarray, R: np.ndarray, t: np.ndarray, projection: str = "perspective",
    depth: np.ndarray | None = None, max_px: float = 0.5, max_depth_m: float = 1e-3,
) -> CheckResult:  # fmt: skip
    """Each foreground pixel's surface point projects back onto the pixel's centre.

    Args:
        face_id: (H, W) int32 (-1 background); barycentric: (H, W, 3) float.
        vertices: (V, 3) world vertices of the frame; faces (F, 3).
        K, R, t, projection: the stored camera of the frame.
        depth: optional (H, W) rendered camera z, compared with the point's z.
    """
    rows, cols = np.nonzero(face_id >= 0)
    if rows.size == 0:
        return CheckResult("surface_reprojection", False, 0, 0, float("inf"), "no foreground pixel")
    fid = face_id[rows, cols]
    if fid.max() >= len(faces):
        return CheckResult("surface_reprojection", False, rows.size, rows.size, float("inf"), f"face_id {fid.max()} >= {len(faces)} faces")
    b = barycentric[rows, cols].astype(np.float64)
    tri = np.asarray(vertices, np.float64)[np.asarray(faces)[fid]]  # (N, 3, 3)
    point = np.einsum("nk,nkc->nc", b, tri)
    uv, z = project(point, K, R, t, projection)
    err = np.hypot(uv[:, 0] - cols, uv[:, 1] - rows)
    bad = err > max_px
    msg = f"max reprojection {err.max():.3f} px over {rows.size} px (limit {max_px})"
    if depth is not None:
        dz = np.abs(depth[rows, cols] - z)
        bad |= dz > max_depth_m
        msg += f", max depth error {dz.max() * 1000:.3f} mm"
    return CheckResult("surface_reprojection", not bad.any(), rows.size, int(bad.sum()), float(err.max()), msg)


def check_visibility(
    visible: np.ndarray, joints2d: np.ndarray, joints_depth: np.ndarray, depth: np.ndarray,
    tolerance_m: float | np.ndarray = 0.1,
) -> CheckResult:  # fmt: skip
    """Stored visibility flags equal the ones recomputed from the rendered depth."""
    want = joint_visibility(joints2d, joints_depth, depth, tolerance_m)
    got = np.asarray(visible, bool)
    diff = np.flatnonzero(want != got)
    return CheckResult(
        "visibility", diff.size == 0, got.size, int(diff.size), float(diff.size),
        f"{diff.size} of {got.size} visibility flags disagree with the depth buffer: {diff[:8].tolist()}",
    )  # fmt: skip


def check_frame(
    iuv: np.ndarray, depth: np.ndarray, joints2d: np.ndarray, joints_depth: np.ndarray,
    visible: np.ndarray, part_sets: list[frozenset[int]], tolerance_m: float | np.ndarray,
    face_id: np.ndarray | None = None, barycentric: np.ndarray | None = None,
    vertices: np.ndarray | None = None, faces: np.ndarray | None = None,
    K: np.ndarray | None = None, R: np.ndarray | None = None, t: np.ndarray | None = None,
    projection: str = "perspective",
) -> list[CheckResult]:  # fmt: skip
    """Every check that the given fields allow, for one stored frame.

    The reprojection check runs when face_id, barycentric, vertices, faces, K, R, t are given.
    """
    results = [
        check_joints_on_parts(iuv, joints2d, visible, part_sets),
        check_visibility(visible, joints2d, joints_depth, depth, tolerance_m),
    ]
    if all(x is not None for x in (face_id, barycentric, vertices, faces, K, R, t)):
        results.append(check_surface_reprojection(face_id, barycentric, vertices, faces, K, R, t, projection, depth))  # type: ignore[arg-type]
    return results
