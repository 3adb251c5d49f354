"""DensePose part assignment of the template's faces (see ``mocagen.body.atlas`` for the
numbering and the front/back rule) and the mirror tables it relies on.

Shapes: V vertices, F faces, 58 joints (mocagen.body.skeleton order).
"""

from __future__ import annotations

from dataclasses import dataclass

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


def _majority_filter(labels: np.ndarray, weights: sp.csr_matrix, active: np.ndarray, iters: int) -> np.ndarray:
    """Relabel a cell when more than half of its boundary (``weights`` (C, C): shared edges)
    borders one other label: removes spikes and single-cell notches."""
    labels = labels.copy()
    n_labels = int(labels.max()) + 1
    for _ in range(iters):
        onehot = sp.csr_matrix((np.ones(len(labels)), (np.arange(len(labels)), labels)), shape=(len(labels), n_labels))
        votes = (weights @ onehot).toarray()
        top = votes.argmax(1)
        change = active & (top != labels) & (votes[np.arange(len(labels)), top] > 0.5 * votes.sum(1))
        if not change.any():
            break
        labels[change] = top[change]
    return labels


KAPPA = 0.2  # area cost of relabelling a face, see _smooth_boundaries


def _smooth_boundaries(
    labels: np.ndarray, vertices: np.ndarray, faces: np.ndarray, active: np.ndarray, iters: int = 30
) -> np.ndarray:
    """Shorten part boundaries by relabelling single faces (iterated conditional modes).

    Energy: boundary length plus, per face moved away from its input label, ``KAPPA`` times
    its area over the median edge length. A staircase step across a quad becomes the quad's
    diagonal; a boundary never migrates because moving it costs area and gains no length.
    Conflicts are avoided by moving only faces whose gain beats all their neighbours'.
    """
    nb = uvlib.face_neighbours(faces)
    p = vertices[faces].astype(np.float64)
    edge_len = np.stack([np.linalg.norm(p[:, (k + 1) % 3] - p[:, k], axis=1) for k in range(3)], 1)
    edge_len = np.where(nb >= 0, edge_len, 0.0)
    nb = np.where(nb >= 0, nb, np.arange(len(faces))[:, None])
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    cost = KAPPA * area / np.median(edge_len[edge_len > 0])
    init, labels = labels, labels.copy()
    for _ in range(iters):
        nbl = labels[nb]
        cand = np.concatenate([labels[:, None], nbl], axis=1)  # (F, 4)
        energy = (edge_len[:, None, :] * (cand[:, :, None] != nbl[:, None, :])).sum(2)
        energy += cost[:, None] * (cand != init[:, None])
        best = energy.argmin(1)
        gain = np.where(active, energy[:, 0] - energy[np.arange(len(faces)), best], 0.0)
        gain[~(gain > 1e-12)] = 0.0
        move = (gain > 0) & (gain[:, None] >= np.where(nb != np.arange(len(faces))[:, None], gain[nb], -1.0)).all(1)
        if not move.any():
            break
        labels[move] = cand[np.arange(len(faces)), best][move]
    return labels


def face_cells(faces: np.ndarray) -> np.ndarray:
    """(F,) cell of each face: faces 2i and 2i+1 form one quad cell when every such pair
    shares an edge (a triangulated quad mesh, as anny's), else every face is its own cell.
    Labelling quads keeps part boundaries on the quad grid's edge loops."""
    F = len(faces)
    if F and F % 2 == 0:
        a, b = faces[0::2], faces[1::2]
        if ((a[:, :, None] == b[:, None, :]).any(2).sum(1) == 2).all():
            return np.arange(F) // 2
    return np.arange(F)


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


def _all_discs(parts: np.ndarray, faces: np.ndarray, skin: np.ndarray) -> bool:
    return all(uvlib.disc_check(faces[skin & (parts == p)]).is_disc for p in np.unique(parts[skin]))


def assign_parts(
    vertices: np.ndarray, faces: np.ndarray, skin_weights: np.ndarray, joints: np.ndarray, vertex_flip: np.ndarray
) -> np.ndarray:
    """DensePose part (F,) int64 in 1..24 of every face.

    Args: vertices (V, 3), faces (F, 3), skin_weights (V, 58), joints (58, 3) rest joints,
    vertex_flip (V,) mirror vertex of each vertex.
    """
    adjacency = uvlib.face_adjacency(faces)
    skin = skin_faces(faces, adjacency)
    centroids = vertices[faces].astype(np.float64).mean(1)
    mirror = face_mirror(faces, vertex_flip)
    # 0. Work on cells (quads where the mesh has them): (C, C) shared-edge weights, cell means.
    cell = face_cells(faces)
    n_cells = int(cell.max()) + 1
    member = sp.csr_matrix((np.ones(len(faces)), (np.arange(len(faces)), cell)), shape=(len(faces), n_cells))
    weights = (member.T @ adjacency.astype(np.float64) @ member).tolil()
    weights.setdiag(0)
    weights = weights.tocsr()
    cell_adj = (weights > 0).astype(np.int8).tocsr()
    size = np.asarray(member.sum(0)).ravel()
    cell_mean = sp.diags(1.0 / size) @ member.T
    cell_skin = np.asarray(cell_mean @ skin.astype(np.float64)).ravel() > 0.5
    cell_centre = np.asarray(cell_mean @ centroids)
    # 1. Segments: argmax of the smoothed summed skin weights, one island each, spikes removed.
    seg = np.asarray(cell_mean @ _segment_scores(skin_weights, faces, smooth_iters=8)).argmax(1)
    seg = _merge_islands(seg, cell_adj, cell_skin)
    seg = _merge_islands(_majority_filter(seg, weights, cell_skin, 20), cell_adj, cell_skin)
    # 2. Split each segment into its DensePose parts; clean up; left half copied to the right.
    parts = np.zeros(n_cells, dtype=np.int64)
    for s, segment in enumerate(SEGMENTS):
        parts[seg == s] = _split_segment(segment, cell_centre, seg == s, joints)
    parts = _merge_islands(_majority_filter(parts, weights, cell_skin, 20), cell_adj, cell_skin)[cell]
    smooth = _merge_islands(_smooth_boundaries(parts, vertices, faces, skin), adjacency, skin)
    parts = _symmetrize(smooth if _all_discs(smooth, faces, skin) else parts, centroids, mirror)
    # 3. Extra shells take the part of the nearest skin face.
    if (~skin).any():
        near = cKDTree(centroids[skin]).query(centroids[~skin])[1]
        parts[~skin] = parts[skin][near]
        parts = _symmetrize(parts, centroids, mirror)
    return parts


def part_axis(part: int) -> tuple[str, str]:
    """(proximal, distal) joint names of the segment holding ``part``."""
    for seg in SEGMENTS:
        if part in seg.parts:
            return seg.axis
    raise ValueError(part)


def mirror_corners(faces: np.ndarray, vertex_flip: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mirror face (F,) (-1 if none) and, per corner (F, 3), the mirror face's corner
    holding the mirror vertex."""
    mirror = face_mirror(faces, vertex_flip)
    target = vertex_flip[faces]  # (F, 3)
    other = faces[np.maximum(mirror, 0)]  # (F, 3)
    corner = np.argmax(other[:, None, :] == target[:, :, None], axis=2)
    return mirror, corner
