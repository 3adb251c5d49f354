"""DensePose-style IUV atlas of the body template: 24 parts, one disc chart each.

Part numbering is DensePose's (../shared/docs/CONVENTIONS.md). Which of each pair is
which is mocagen's choice, fixed here and in the README ("IUV atlas"), and follows the
most used third-party table (DensePose-COCO tools, e.g. ``DP_partIdx``):

====  ===========================  ====  ===========================
I     part                         I     part
====  ===========================  ====  ===========================
1     torso back                   2     torso front
3     right hand                   4     left hand
5     left foot                    6     right foot
7     upper leg right, back        9     upper leg right, front
8     upper leg left, back         10    upper leg left, front
11    lower leg right, back        13    lower leg right, front
12    lower leg left, back         14    lower leg left, front
15    upper arm left, front        17    upper arm left, back
16    upper arm right, front       18    upper arm right, back
19    lower arm left, back         21    lower arm left, front
20    lower arm right, back        22    lower arm right, front
23    head right half (x < 0)      24    head left half (x > 0)
====  ===========================  ====  ===========================

"Right" is the person's right (-X in the template frame). Segments come from the
skin weights summed per body segment (the neck belongs to the head, as in DensePose;
collars, spine and pelvis to the torso; the shoulder joint's skin to the upper arm).
Front/back is the side of the limb's coronal plane (the plane through the segment's
centroid containing the bone and the direction orthogonal to both the bone and +Z) in
the rest pose; the torso's front/back cut follows the torso's mid-depth per height.

Charts: (U, V) in [0, 1] per part from a least-squares conformal map. V runs along the
body (up for torso and head, towards the distal end for limbs, hands and feet). Right
charts are exact copies of the left ones through ``vertex_flip``, so mirroring an IUV
image needs only the label permutation; torso charts are symmetric about U = 0.5 and a
mirror maps U -> 1 - U there (``flip_iuv``). Closed extra shells (eyeballs, teeth) get the
part and the (U, V) of the nearest skin vertex; they are not charts of their own.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from mocagen.body import uv as uvlib
from mocagen.body.skeleton import JOINT_INDEX, JOINT_NAMES

NUM_PARTS = 24
# DensePose POINT_LABEL_SYMMETRIES: part i of a mirrored image is part PART_FLIP[i].
PART_FLIP = np.array(
    [0, 1, 2, 4, 3, 6, 5, 8, 7, 10, 9, 12, 11, 14, 13, 16, 15, 18, 17, 20, 19, 22, 21, 24, 23],
    dtype=np.int64,
)
TORSO_PARTS = (1, 2)  # self-symmetric: a mirror maps U -> 1 - U
PART_NAMES = (
    "background", "torso back", "torso front", "right hand", "left hand", "left foot", "right foot",
    "upper leg right back", "upper leg left back", "upper leg right front", "upper leg left front",
    "lower leg right back", "lower leg left back", "lower leg right front", "lower leg left front",
    "upper arm left front", "upper arm right front", "upper arm left back", "upper arm right back",
    "lower arm left back", "lower arm right back", "lower arm left front", "lower arm right front",
    "head right", "head left",
)  # fmt: skip
_FINGERS = ("thumb1", "thumb2", "thumb3", "index1", "index2", "index3", "middle2", "middle3",
            "ring1", "ring2", "ring3", "pinky1", "pinky2", "pinky3")  # fmt: skip


@dataclass(frozen=True)
class Segment:
    """A body segment: its joints' skin, its DensePose parts and how it is split.

    parts: (back, front) for split="front_back", (right, left) for "left_right",
    (part,) for None. axis: (proximal, distal) joint names; V runs along it.
    """

    name: str
    joints: tuple[str, ...]
    parts: tuple[int, ...]
    axis: tuple[str, str]
    split: str | None


def _segments() -> tuple[Segment, ...]:
    segs = [
        Segment("torso", ("root", "pelvis", "spine1", "spine2", "spine3", "spine4", "spine5",
                          "left_collar", "right_collar"), (1, 2), ("pelvis", "spine5"), "front_back"),
        Segment("head", ("neck", "neck2", "neck3", "head", "head_top"), (23, 24), ("neck", "head_top"), "left_right"),
    ]  # fmt: skip
    side_parts = {  # segment -> (right parts, left parts)
        "hand": ((3,), (4,)), "foot": ((6,), (5,)),
        "upper_leg": ((7, 9), (8, 10)), "lower_leg": ((11, 13), (12, 14)),
        "upper_arm": ((18, 16), (17, 15)), "lower_arm": ((20, 22), (19, 21)),
    }  # fmt: skip
    joints = {"hand": ("wrist", "hand") + _FINGERS, "foot": ("ankle", "foot"), "upper_leg": ("hip",),
              "lower_leg": ("knee",), "upper_arm": ("shoulder",), "lower_arm": ("elbow",)}  # fmt: skip
    axes = {"hand": ("wrist", "hand"), "foot": ("ankle", "foot"), "upper_leg": ("hip", "knee"),
            "lower_leg": ("knee", "ankle"), "upper_arm": ("shoulder", "elbow"), "lower_arm": ("elbow", "wrist")}  # fmt: skip
    for side, k in (("left", 1), ("right", 0)):
        for seg, parts in side_parts.items():
            p = parts[k]
            segs.append(Segment(
                f"{side}_{seg}", tuple(f"{side}_{j}" for j in joints[seg]), p,
                (f"{side}_{axes[seg][0]}", f"{side}_{axes[seg][1]}"), "front_back" if len(p) == 2 else None,
            ))  # fmt: skip
    return tuple(segs)


SEGMENTS = _segments()


def _vertex_adjacency(faces: np.ndarray, n_vertices: int) -> sp.csr_matrix:
    """(V, V) row-normalized vertex adjacency (uniform Laplacian smoothing operator)."""
    i = faces[:, [0, 1, 2, 1, 2, 0]].ravel()
    j = faces[:, [1, 2, 0, 0, 1, 2]].ravel()
    a = sp.coo_matrix((np.ones(len(i)), (i, j)), shape=(n_vertices, n_vertices)).tocsr()
    a.data[:] = 1.0
    deg = np.asarray(a.sum(1)).ravel()
    return sp.diags(1.0 / np.maximum(deg, 1.0)) @ a


def _segment_scores(skin_weights: np.ndarray, faces: np.ndarray, smooth_iters: int) -> np.ndarray:
    """(V, 58) skin weights -> (F, S) per-face segment score, smoothed over the surface."""
    g = np.zeros((len(JOINT_NAMES), len(SEGMENTS)))
    for s, seg in enumerate(SEGMENTS):
        g[[JOINT_INDEX[j] for j in seg.joints], s] = 1.0
    scores = np.asarray(skin_weights, np.float64) @ g
    walk = _vertex_adjacency(faces, len(scores))
    for _ in range(smooth_iters):
        scores = 0.5 * (scores + walk @ scores)
    return scores[faces].mean(1)


def _majority_filter(labels: np.ndarray, neighbours: np.ndarray, active: np.ndarray, iters: int) -> np.ndarray:
    """Relabel a face whose edge neighbours (F, 3) agree 2 or 3 to 1 on another label."""
    labels = labels.copy()
    for _ in range(iters):
        nb = labels[neighbours]
        two = np.where(nb[:, 0] == nb[:, 1], nb[:, 0], np.where(nb[:, 2] == nb[:, 1], nb[:, 1],
                                                                 np.where(nb[:, 0] == nb[:, 2], nb[:, 0], -1)))  # fmt: skip
        change = active & (two >= 0) & (two != labels)
        if not change.any():
            break
        labels[change] = two[change]
    return labels


def _merge_islands(labels: np.ndarray, adjacency: sp.csr_matrix, active: np.ndarray) -> np.ndarray:
    """Keep the largest edge-connected component of each label among ``active`` faces; give
    every smaller island the label it shares most edges with. Repeats until stable."""
    labels = labels.copy()
    coo = sp.triu(adjacency).tocoo()
    for _ in range(20):
        changed = False
        for lab in np.unique(labels[active]):
            n, comp = uvlib.face_components(adjacency, active & (labels == lab))
            if n <= 1:
                continue
            keep = np.argmax(np.bincount(comp[comp >= 0]))
            for c in range(n):
                if c == keep:
                    continue
                isl = comp == c
                across = np.concatenate([labels[coo.col[isl[coo.row] & ~isl[coo.col] & active[coo.col]]],
                                         labels[coo.row[isl[coo.col] & ~isl[coo.row] & active[coo.row]]]])  # fmt: skip
                if len(across):
                    labels[isl] = np.bincount(across).argmax()
                    changed = True
        if not changed:
            break
    return labels


def _split_segment(seg: Segment, centroids: np.ndarray, in_seg: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """DensePose part of each face of segment ``seg`` (centroids (F, 3), in_seg (F,) bool)."""
    c = centroids[in_seg]
    if seg.split is None:
        return np.full(len(c), seg.parts[0], dtype=np.int64)
    if seg.split == "left_right":
        return np.where(c[:, 0] > 0, seg.parts[1], seg.parts[0])
    if seg.name == "torso":
        # Mid-depth of the torso per height (2 cm bins): a cut along the flanks and over the shoulders.
        edges = np.arange(c[:, 1].min(), c[:, 1].max() + 0.02, 0.02)
        bins = np.clip(np.digitize(c[:, 1], edges) - 1, 0, len(edges) - 1)
        mid = np.array([0.5 * (c[bins == b, 2].min() + c[bins == b, 2].max()) if (bins == b).any() else np.nan
                        for b in range(len(edges))])  # fmt: skip
        ok = ~np.isnan(mid)
        mid = np.interp(np.arange(len(edges)), np.flatnonzero(ok), mid[ok])
        mid = np.convolve(np.pad(mid, 2, mode="edge"), np.ones(5) / 5, mode="valid")
        front = c[:, 2] > np.interp(c[:, 1], edges + 0.01, mid)
    else:
        a, b = joints[JOINT_INDEX[seg.axis[0]]], joints[JOINT_INDEX[seg.axis[1]]]
        d = (b - a) / np.linalg.norm(b - a)
        n = np.array([0.0, 0.0, 1.0]) - d[2] * d
        n /= np.linalg.norm(n)
        front = (c - c.mean(0)) @ n > 0
    return np.where(front, seg.parts[1], seg.parts[0])


def face_mirror(faces: np.ndarray, vertex_flip: np.ndarray) -> np.ndarray:
    """(F,) index of the mirror image of each face (-1 where the mirror is not a face)."""
    n = int(faces.max()) + 1

    def key(f: np.ndarray) -> np.ndarray:
        s = np.sort(f.astype(np.int64), axis=1)
        return (s[:, 0] * n + s[:, 1]) * n + s[:, 2]

    k = key(faces)
    order = np.argsort(k)
    km = key(vertex_flip[faces])
    pos = np.clip(np.searchsorted(k[order], km), 0, len(k) - 1)
    return np.where(k[order][pos] == km, order[pos], -1)


def vertex_mirror(vertices: np.ndarray) -> np.ndarray:
    """(V,) int64: nearest vertex of the x-mirrored mesh."""
    return cKDTree(vertices).query(vertices * np.array([-1.0, 1.0, 1.0]))[1].astype(np.int64)


def skin_faces(faces: np.ndarray, adjacency: sp.csr_matrix | None = None) -> np.ndarray:
    """(F,) bool: faces of the largest edge-connected shell (the skin); the rest are
    closed extra shells such as eyeballs and teeth."""
    adjacency = uvlib.face_adjacency(faces) if adjacency is None else adjacency
    _, comp = uvlib.face_components(adjacency, np.ones(len(faces), bool))
    return comp == np.bincount(comp).argmax()


def _symmetrize(parts: np.ndarray, centroids: np.ndarray, mirror: np.ndarray) -> np.ndarray:
    """Copy the labels of the x > 0 half onto the x < 0 half through the face mirror."""
    parts = parts.copy()
    right = (centroids[:, 0] < 0) & (mirror >= 0)
    parts[right] = PART_FLIP[parts[mirror[right]]]
    return parts


def assign_parts(
    vertices: np.ndarray, faces: np.ndarray, skin_weights: np.ndarray, joints: np.ndarray, vertex_flip: np.ndarray
) -> np.ndarray:
    """DensePose part (F,) int64 in 1..24 of every face.

    Args: vertices (V, 3), faces (F, 3), skin_weights (V, 58), joints (58, 3) rest joints,
    vertex_flip (V,) mirror vertex of each vertex.
    """
    adjacency = uvlib.face_adjacency(faces)
    neighbours = uvlib.face_neighbours(faces)
    neighbours = np.where(neighbours >= 0, neighbours, np.arange(len(faces))[:, None])
    skin = skin_faces(faces, adjacency)
    centroids = vertices[faces].astype(np.float64).mean(1)
    mirror = face_mirror(faces, vertex_flip)
    # 1. Segments: argmax of the smoothed summed skin weights, one island each, spikes removed.
    seg = _segment_scores(skin_weights, faces, smooth_iters=8).argmax(1)
    seg = _merge_islands(_majority_filter(_merge_islands(seg, adjacency, skin), neighbours, skin, 20),
                         adjacency, skin)  # fmt: skip
    # 2. Split each segment into its DensePose parts.
    parts = np.zeros(len(faces), dtype=np.int64)
    for s, segment in enumerate(SEGMENTS):
        parts[seg == s] = _split_segment(segment, centroids, seg == s, joints)
    parts = _symmetrize(parts, centroids, mirror)
    parts = _merge_islands(_majority_filter(parts, neighbours, skin, 20), adjacency, skin)
    parts = _symmetrize(parts, centroids, mirror)
    # 3. Extra shells take the part of the nearest skin face.
    if (~skin).any():
        near = cKDTree(centroids[skin]).query(centroids[~skin])[1]
        parts[~skin] = parts[skin][near]
        parts = _symmetrize(parts, centroids, mirror)
    return parts


def _part_axis(part: int) -> tuple[str, str]:
    for seg in SEGMENTS:
        if part in seg.parts:
            return seg.axis
    raise ValueError(part)


def _chart(vertices: np.ndarray, faces: np.ndarray, part: int, joints: np.ndarray, vertex_flip: np.ndarray) -> np.ndarray:
    """Conformal chart of one left-side or torso part -> (V, 2) uv (0 off the part), in [0, 1]."""
    used = np.unique(faces)
    a, b = (joints[JOINT_INDEX[j]] for j in _part_axis(part))
    d = (b - a) / np.linalg.norm(b - a)
    candidates = used
    if part in TORSO_PARTS:  # pin two midline vertices so that U = 0 is the mirror line
        candidates = used[vertex_flip[used] == used]
    s = vertices[candidates].astype(np.float64) @ d
    pins = candidates[[s.argmin(), s.argmax()]]
    pin_uv = np.array([[0.0, 0.0], [0.0, float(np.linalg.norm(vertices[pins[1]] - vertices[pins[0]]))]])
    uv = uvlib.lscm(vertices, faces, pins, pin_uv)
    if np.median(uvlib.signed_uv_area(uv[faces])) < 0:  # keep charts as seen from outside
        uv[:, 0] *= -1
    if part in TORSO_PARTS:  # exact symmetry about U = 0
        uv[used] = 0.5 * (uv[used] + uv[vertex_flip[used]] * np.array([-1.0, 1.0]))
    return _normalize(uv, used, centre_u=0.0 if part in TORSO_PARTS else None)


def _normalize(uv: np.ndarray, used: np.ndarray, centre_u: float | None, margin: float = 0.02) -> np.ndarray:
    """Scale uv[used] uniformly into [margin, 1 - margin]^2, centred (U centre fixed if given)."""
    lo, hi = uv[used].min(0), uv[used].max(0)
    centre = 0.5 * (lo + hi)
    if centre_u is not None:
        centre[0] = centre_u
        half_u = np.abs(uv[used, 0] - centre_u).max()
        lo[0], hi[0] = centre_u - half_u, centre_u + half_u
    scale = (1.0 - 2.0 * margin) / max(float((hi - lo).max()), 1e-12)
    out = np.zeros_like(uv)
    out[used] = 0.5 + (uv[used] - centre) * scale
    return out


@dataclass
class Atlas:
    """The IUV atlas of a template.

    face_parts: (F,) uint8 part 1..24; corner_uv: (F, 3, 2) float32 (U, V) in [0, 1] per face
    corner; vertex_flip: (V,) int64 mirror vertex; part_flip: (25,) int64 label permutation
    of a mirror (PART_FLIP); report: atlas_report() of the result.
    """

    face_parts: np.ndarray
    corner_uv: np.ndarray
    vertex_flip: np.ndarray
    part_flip: np.ndarray = field(default_factory=lambda: PART_FLIP.copy())
    report: dict[str, Any] = field(default_factory=dict)


def _primary_parts() -> list[int]:
    """Parts whose chart is computed (torso and left side); the others are mirror copies."""
    return [p for p in range(1, NUM_PARTS + 1) if PART_FLIP[p] == p or "left" in PART_NAMES[p]]


def build_corner_uv(
    vertices: np.ndarray, faces: np.ndarray, face_parts: np.ndarray, joints: np.ndarray, vertex_flip: np.ndarray
) -> np.ndarray:
    """(F, 3, 2) float32 corner uv: a conformal chart per torso/left part, mirrored to the right."""
    skin = skin_faces(faces)
    corner_uv = np.zeros((len(faces), 3, 2), dtype=np.float64)
    for part in _primary_parts():
        for p, flip in ((part, False), (int(PART_FLIP[part]), True)):
            if flip and p == part:
                continue
            mask = face_parts == p
            chart_faces = faces[mask & skin]
            if not flip:
                chart = _chart(vertices, chart_faces, part, joints, vertex_flip)
            # the mirror part reads the primary chart at the mirror vertex
            lookup = vertex_flip if flip else np.arange(len(vertices))
            corner_uv[mask & skin] = chart[lookup[chart_faces]]
            if not flip:
                own = np.unique(chart_faces)
                tree = cKDTree(vertices[own])
            extra = mask & ~skin
            if extra.any():  # closed extra shells: uv of the nearest skin vertex of the primary part
                near = own[tree.query(vertices[lookup[faces[extra]]].reshape(-1, 3))[1]]
                corner_uv[extra] = chart[near].reshape(-1, 3, 2)
    return np.clip(corner_uv, 0.0, 1.0).astype(np.float32)


def build_atlas(vertices: np.ndarray, faces: np.ndarray, skin_weights: np.ndarray, joints: np.ndarray) -> Atlas:
    """The DensePose-style atlas of a left/right symmetric template.

    Args:
        vertices: (V, 3) rest vertices (metres, Y up, facing +Z, left = +X).
        faces: (F, 3) int triangles; skin_weights: (V, 58) dense rows summing to 1 in
        skeleton.JOINT_NAMES order; joints: (58, 3) rest joints.
    Returns:
        Atlas (deterministic: no randomness).
    """
    vertices = np.asarray(vertices, np.float64)
    faces = np.asarray(faces, np.int64)
    joints = np.asarray(joints, np.float64)
    vertex_flip = vertex_mirror(vertices)
    parts = assign_parts(vertices, faces, np.asarray(skin_weights), joints, vertex_flip)
    corner_uv = build_corner_uv(vertices, faces, parts, joints, vertex_flip)
    face_parts = parts.astype(np.uint8)
    report = atlas_report(vertices, faces, face_parts, corner_uv, vertex_flip)
    return Atlas(face_parts, corner_uv, vertex_flip, PART_FLIP.copy(), report)


def mirror_corners(faces: np.ndarray, vertex_flip: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mirror face (F,) (-1 if none) and, per corner (F, 3), the mirror face's corner
    holding the mirror vertex."""
    mirror = face_mirror(faces, vertex_flip)
    target = vertex_flip[faces]  # (F, 3)
    other = faces[np.maximum(mirror, 0)]  # (F, 3)
    corner = np.argmax(other[:, None, :] == target[:, :, None], axis=2)
    return mirror, corner


def mirrored_uv(corner_uv: np.ndarray, face_parts: np.ndarray) -> np.ndarray:
    """The uv a mirror image must show: U -> 1 - U on the torso, unchanged elsewhere."""
    out = corner_uv.astype(np.float64).copy()
    torso = np.isin(face_parts, TORSO_PARTS)
    out[torso, :, 0] = 1.0 - out[torso, :, 0]
    return out


def _chart_orientation(faces_uv: np.ndarray) -> tuple[int, int]:
    """(flipped, degenerate) triangles of one chart: sign against the chart's majority."""
    area = uvlib.signed_uv_area(faces_uv)
    sign = 1.0 if (area > 0).sum() >= (area < 0).sum() else -1.0
    return int((area * sign < 0).sum()), int((area == 0).sum())


def atlas_report(
    vertices: np.ndarray, faces: np.ndarray, face_parts: np.ndarray, corner_uv: np.ndarray, vertex_flip: np.ndarray
) -> dict[str, Any]:
    """Figures of an atlas, JSON-able. Topology, orientation and distortion are measured
    on the skin (largest shell); ``extra_shell_faces`` counts the faces left out.

    Keys: parts {I: {name, faces, components, euler, boundary_loops, pinches, disc,
    flipped, degenerate, distortion_mean_deg, distortion_p95_deg}}, empty_parts,
    disconnected_parts, non_disc_parts, uv_min, uv_max, flipped_triangles,
    degenerate_triangles, mirror_error, mirror_label_mismatches, faces_without_mirror,
    distortion_mean_deg, distortion_p95_deg, extra_shell_faces.
    """
    vertices = np.asarray(vertices, np.float64)
    faces = np.asarray(faces, np.int64)
    face_parts = np.asarray(face_parts).astype(np.int64)
    corner_uv = np.asarray(corner_uv, np.float64)
    skin = skin_faces(faces)
    distortion = uvlib.angle_distortion_deg(vertices, faces, corner_uv)
    parts: dict[int, dict[str, Any]] = {}
    for p in range(1, NUM_PARTS + 1):
        m = (face_parts == p) & skin
        disc = uvlib.disc_check(faces[m])
        flipped, degenerate = _chart_orientation(corner_uv[m]) if m.any() else (0, 0)
        dist = distortion[m]
        parts[p] = {
            "name": PART_NAMES[p], "faces": int(m.sum()), "components": disc.components, "euler": disc.euler,
            "boundary_loops": disc.boundary_loops, "pinches": disc.pinches, "disc": disc.is_disc,
            "flipped": flipped, "degenerate": degenerate,
            "distortion_mean_deg": float(dist.mean()) if m.any() else 0.0,
            "distortion_p95_deg": float(np.percentile(dist, 95)) if m.any() else 0.0,
        }  # fmt: skip
    mirror, corner = mirror_corners(faces, vertex_flip)
    has = mirror >= 0
    want = mirrored_uv(corner_uv, face_parts)[has]
    got = corner_uv[mirror[has][:, None], corner[has]]
    return {
        "parts": parts,
        "empty_parts": [p for p, r in parts.items() if r["faces"] == 0],
        "disconnected_parts": [p for p, r in parts.items() if r["components"] > 1],
        "non_disc_parts": [p for p, r in parts.items() if not r["disc"]],
        "uv_min": float(corner_uv.min()), "uv_max": float(corner_uv.max()),
        "flipped_triangles": sum(r["flipped"] for r in parts.values()),
        "degenerate_triangles": sum(r["degenerate"] for r in parts.values()),
        "mirror_error": float(np.abs(got - want).max()) if has.any() else 0.0,
        "mirror_label_mismatches": int((face_parts[mirror[has]] != PART_FLIP[face_parts[has]]).sum()),
        "faces_without_mirror": int((~has).sum()),
        "distortion_mean_deg": float(distortion[skin].mean()),
        "distortion_p95_deg": float(np.percentile(distortion[skin], 95)),
        "extra_shell_faces": int((~skin).sum()),
    }  # fmt: skip


def flip_iuv(iuv: np.ndarray) -> np.ndarray:
    """Horizontal mirror of an 8-bit IUV image (H, W, 3) uint8 (channels I, U*255, V*255).

    x -> W - 1 - x; I -> PART_FLIP[I]; on the torso (I in 1, 2) U -> 255 - U; V unchanged.
    Exact for images whose U, V were rounded (not truncated) to 8 bits.
    """
    out = np.ascontiguousarray(iuv[:, ::-1]).copy()
    labels = out[..., 0]
    torso = np.isin(labels, TORSO_PARTS)
    out[..., 1][torso] = 255 - out[..., 1][torso]
    out[..., 0] = PART_FLIP[labels].astype(out.dtype)
    return out
