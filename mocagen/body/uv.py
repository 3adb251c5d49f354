"""Triangle-mesh topology and conformal (LSCM) parameterization, numpy + scipy.sparse only.

The IUV atlas (``mocagen.body.atlas``) cuts the body into 24 disc-shaped charts; this
module holds the geometry it needs: edge adjacency, connected components, the disc
test, least-squares conformal maps (Lévy et al. 2002) and the distortion figures.
Shapes: V vertices, F faces (int, counter-clockwise seen from outside).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import spsolve


@dataclass(frozen=True)
class EdgeTopology:
    """Unique undirected edges of a face set.

    edges: (E, 2) int64 sorted vertex pairs; face_edges: (F, 3) edge of corner pair
    (0,1), (1,2), (2,0); edge_faces: (E,) number of faces using each edge.
    """

    edges: np.ndarray
    face_edges: np.ndarray
    edge_faces: np.ndarray


def edge_topology(faces: np.ndarray) -> EdgeTopology:
    """Edges of ``faces`` (F, 3) -> EdgeTopology."""
    half = np.stack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]], axis=1).reshape(-1, 2)
    half = np.sort(half, axis=1)
    edges, inverse, counts = np.unique(half, axis=0, return_inverse=True, return_counts=True)
    return EdgeTopology(edges.astype(np.int64), inverse.reshape(-1, 3).astype(np.int64), counts)


def face_adjacency(faces: np.ndarray) -> sp.csr_matrix:
    """(F, F) symmetric 0/1 matrix: faces sharing an edge (manifold edges only)."""
    topo = edge_topology(faces)
    F = len(faces)
    owner = np.repeat(np.arange(F), 3)
    order = np.argsort(topo.face_edges.ravel(), kind="stable")
    e_sorted = topo.face_edges.ravel()[order]
    same = e_sorted[1:] == e_sorted[:-1]
    a, b = owner[order][:-1][same], owner[order][1:][same]
    adj = sp.coo_matrix((np.ones(len(a)), (a, b)), shape=(F, F)).tocsr()
    return ((adj + adj.T) > 0).astype(np.int8).tocsr()


def face_components(adjacency: sp.csr_matrix, mask: np.ndarray) -> tuple[int, np.ndarray]:
    """Edge-connected components of the faces in ``mask`` (F,) bool.

    Returns (count, labels (F,) int64 with -1 outside the mask)."""
    idx = np.flatnonzero(mask)
    labels = np.full(mask.shape[0], -1, dtype=np.int64)
    if len(idx) == 0:
        return 0, labels
    n, lab = connected_components(adjacency[idx][:, idx], directed=False)
    labels[idx] = lab
    return int(n), labels


@dataclass(frozen=True)
class DiscCheck:
    """Topology of one face set: a disc has components 1, euler 1, boundary_loops 1, pinches 0."""

    components: int
    euler: int
    boundary_loops: int
    pinches: int

    @property
    def is_disc(self) -> bool:
        return (self.components, self.euler, self.boundary_loops, self.pinches) == (1, 1, 1, 0)


def disc_check(faces: np.ndarray) -> DiscCheck:
    """Connected components, Euler characteristic V - E + F, boundary loops and pinch
    vertices (a vertex with more than two boundary edges) of ``faces`` (F, 3)."""
    if len(faces) == 0:
        return DiscCheck(0, 0, 0, 0)
    topo = edge_topology(faces)
    verts = np.unique(faces)
    euler = len(verts) - len(topo.edges) + len(faces)
    n_comp, _ = face_components(face_adjacency(faces), np.ones(len(faces), bool))
    boundary = topo.edges[topo.edge_faces == 1]
    if len(boundary) == 0:
        return DiscCheck(n_comp, int(euler), 0, 0)
    bv, inv = np.unique(boundary.ravel(), return_inverse=True)
    pinches = int((np.bincount(inv) > 2).sum())
    inv = inv.reshape(-1, 2)
    g = sp.coo_matrix((np.ones(len(inv)), (inv[:, 0], inv[:, 1])), shape=(len(bv), len(bv)))
    loops, _ = connected_components(g, directed=False)
    return DiscCheck(n_comp, int(euler), int(loops), pinches)


def _local_triangles(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Each triangle in its own plane: (F, 3, 2) float64 with corner 0 at the origin."""
    p = vertices[faces].astype(np.float64)
    e1 = p[:, 1] - p[:, 0]
    e2 = p[:, 2] - p[:, 0]
    len1 = np.linalg.norm(e1, axis=1)
    x_axis = e1 / np.maximum(len1, 1e-30)[:, None]
    normal = np.cross(e1, e2)
    y_axis = np.cross(normal, x_axis)
    y_axis /= np.maximum(np.linalg.norm(y_axis, axis=1), 1e-30)[:, None]
    q = np.zeros((len(faces), 3, 2))
    q[:, 1, 0] = len1
    q[:, 2, 0] = (e2 * x_axis).sum(1)
    q[:, 2, 1] = (e2 * y_axis).sum(1)
    return q


def lscm(vertices: np.ndarray, faces: np.ndarray, pins: np.ndarray, pin_uv: np.ndarray) -> np.ndarray:
    """Least-squares conformal map of a disc-like face set.

    Args:
        vertices: (V, 3); faces: (F, 3) using only some vertices (others get uv 0);
        pins: (P >= 2,) vertex indices; pin_uv: (P, 2) their fixed coordinates.
    Returns:
        (V, 2) float64 uv; orientation-preserving (counter-clockwise faces stay
        counter-clockwise) wherever the map is locally injective.
    """
    # 1. Per triangle, the complex Cauchy-Riemann residual sum_j W_j (u_j + i v_j) / sqrt(2 A).
    q = _local_triangles(vertices, faces)
    area2 = q[:, 1, 0] * q[:, 2, 1]
    scale = 1.0 / np.sqrt(np.maximum(np.abs(area2), 1e-30))
    w = np.stack([q[:, 2] - q[:, 1], q[:, 0] - q[:, 2], q[:, 1] - q[:, 0]], axis=1)  # (F, 3, 2)
    wr, wi = w[..., 0] * scale[:, None], w[..., 1] * scale[:, None]
    used = np.unique(faces)
    local = np.full(len(vertices), -1, dtype=np.int64)
    local[used] = np.arange(len(used))
    n, F = len(used), len(faces)
    rows = np.repeat(np.arange(F), 3)
    cols = local[faces].ravel()
    mr = sp.csr_matrix((wr.ravel(), (rows, cols)), shape=(F, n))
    mi = sp.csr_matrix((wi.ravel(), (rows, cols)), shape=(F, n))
    # 2. Real form on [u; v]: Re = Mr u - Mi v, Im = Mi u + Mr v.
    a = sp.bmat([[mr, -mi], [mi, mr]]).tocsc()
    fixed = np.concatenate([local[pins], local[pins] + n])
    x_fixed = np.concatenate([pin_uv[:, 0], pin_uv[:, 1]]).astype(np.float64)
    free = np.setdiff1d(np.arange(2 * n), fixed)
    a_free, a_fixed = a[:, free], a[:, fixed]
    rhs = -(a_fixed @ x_fixed)
    # 3. Normal equations; the pinned system is positive definite for a connected disc.
    x = np.empty(2 * n)
    x[fixed] = x_fixed
    x[free] = spsolve((a_free.T @ a_free).tocsc(), a_free.T @ rhs)
    uv = np.zeros((len(vertices), 2))
    uv[used, 0], uv[used, 1] = x[:n], x[n:]
    return uv


def signed_uv_area(corner_uv: np.ndarray) -> np.ndarray:
    """(F, 3, 2) corner uv -> (F,) twice the signed area (positive = counter-clockwise)."""
    d1 = corner_uv[:, 1] - corner_uv[:, 0]
    d2 = corner_uv[:, 2] - corner_uv[:, 0]
    return d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]


def _corner_angles(tri: np.ndarray) -> np.ndarray:
    """(F, 3, D) triangle corners -> (F, 3) interior angles in degrees."""
    out = np.empty(tri.shape[:2])
    for k in range(3):
        a = tri[:, (k + 1) % 3] - tri[:, k]
        b = tri[:, (k + 2) % 3] - tri[:, k]
        cos = (a * b).sum(1) / np.maximum(np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-30)
        out[:, k] = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    return out


def angle_distortion_deg(vertices: np.ndarray, faces: np.ndarray, corner_uv: np.ndarray) -> np.ndarray:
    """(F, 3) |3D corner angle - uv corner angle| in degrees."""
    return np.abs(_corner_angles(vertices[faces].astype(np.float64)) - _corner_angles(corner_uv.astype(np.float64)))


def face_neighbours(faces: np.ndarray) -> np.ndarray:
    """(F, 3) int64: the face across corner edge (0,1), (1,2), (2,0); -1 on a boundary edge."""
    topo = edge_topology(faces)
    fe = topo.face_edges.ravel()
    order = np.argsort(fe, kind="stable")
    out = np.full(len(fe), -1, dtype=np.int64)
    owner = np.repeat(np.arange(len(faces)), 3)
    same = fe[order][1:] == fe[order][:-1]
    a, b = order[:-1][same], order[1:][same]
    out[a], out[b] = owner[b], owner[a]
    return out.reshape(-1, 3)


def _edge_graph(vertices: np.ndarray, edges: np.ndarray, n: int) -> sp.csr_matrix:
    length = np.linalg.norm(vertices[edges[:, 0]] - vertices[edges[:, 1]], axis=1)
    g = sp.coo_matrix((length, (edges[:, 0], edges[:, 1])), shape=(n, n))
    return (g + g.T).tocsr()


def _extremities(graph: sp.csr_matrix, depth: np.ndarray, used: np.ndarray, edges: np.ndarray, radius: float) -> np.ndarray:
    """Vertices deeper than every vertex within ``radius`` along the surface, deepest first."""
    from scipy.sparse.csgraph import dijkstra

    nb_max = np.full(len(depth), -np.inf)
    np.maximum.at(nb_max, edges[:, 0], depth[edges[:, 1]])
    np.maximum.at(nb_max, edges[:, 1], depth[edges[:, 0]])
    tips = []
    for c in np.flatnonzero(used & (depth > 0) & (depth >= nb_max)):
        near = np.isfinite(dijkstra(graph, indices=int(c), limit=radius))
        if not (depth[near] > depth[c]).any():
            tips.append(int(c))
    return np.array(sorted(tips, key=lambda t: (-depth[t], t)), dtype=np.int64)


def extremity_cut(vertices: np.ndarray, faces: np.ndarray, radius: float = 0.02) -> np.ndarray:
    """Cut a disc open towards its extremities (fingertips, toes) so that it flattens.

    Extremities are the vertices farthest (along edges) from the boundary within ``radius``
    metres around them; deepest first, each is joined by the shortest edge path to the
    boundary or to an earlier cut. The cuts form a forest rooted on the boundary, so the
    cut surface is still a disc. Returns (E,) bool over ``edge_topology(faces).edges``.
    """
    from scipy.sparse.csgraph import dijkstra

    topo = edge_topology(faces)
    n = int(faces.max()) + 1
    graph = _edge_graph(vertices.astype(np.float64), topo.edges, n)
    used = np.zeros(n, bool)
    used[faces.ravel()] = True
    sources = np.zeros(n, bool)
    sources[topo.edges[topo.edge_faces == 1].ravel()] = True
    depth = np.where(used, dijkstra(graph, indices=np.flatnonzero(sources), min_only=True), -1.0)
    cut = np.zeros(len(topo.edges), bool)
    index = {(int(a), int(b)): i for i, (a, b) in enumerate(topo.edges)}
    for tip in _extremities(graph, depth, used, topo.edges, radius):
        _, pred, _ = dijkstra(graph, indices=np.flatnonzero(sources), min_only=True, return_predecessors=True)
        node = int(tip)
        while not sources[node]:
            prev = int(pred[node])
            cut[index[(min(node, prev), max(node, prev))]] = True
            sources[node] = True
            node = prev
    return cut


def split_corners(faces: np.ndarray, cut: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Duplicate vertices along cut edges.

    Args: faces (F, 3); cut (E,) bool over edge_topology(faces).edges.
    Returns: new_faces (F, 3) over new vertex ids, new_to_old (N,) original vertex of each.
    Corners of one vertex stay one vertex when their faces are linked, around the vertex,
    by edges that are not cut.
    """
    topo = edge_topology(faces)
    F = len(faces)
    fe = topo.face_edges.ravel()
    order = np.argsort(fe, kind="stable")
    same = fe[order][1:] == fe[order][:-1]
    a, b = order[:-1][same], order[1:][same]  # half-edges (face*3 + k) sharing an edge
    keep = ~cut[fe[a]]
    a, b = a[keep], b[keep]
    # half-edge k of a face runs corner k -> corner k+1; its twin runs the other way
    fa, ka, fb, kb = a // 3, a % 3, b // 3, b % 3
    links = [(fa * 3 + ka, fb * 3 + (kb + 1) % 3), (fa * 3 + (ka + 1) % 3, fb * 3 + kb)]
    rows = np.concatenate([x for x, _ in links])
    cols = np.concatenate([y for _, y in links])
    g = sp.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(3 * F, 3 * F))
    _, comp = connected_components(g, directed=False)
    new_faces = comp.reshape(F, 3)
    new_to_old = np.zeros(comp.max() + 1, dtype=np.int64)
    new_to_old[comp] = faces.ravel()
    return new_faces.astype(np.int64), new_to_old


def _best_position(uv: np.ndarray, ring: np.ndarray, sign: float, cap: float) -> np.ndarray | None:
    """Position of a vertex maximizing the smallest signed area of its triangles (x, a, b),
    ring (K, 2) vertex pairs; an LP in (x, y, t) solved in ring-normalized coordinates.
    None when no position makes them all positive."""
    from scipy.optimize import linprog

    pts = np.vstack([uv[ring[:, 0]], uv[ring[:, 1]]])
    lo, hi = pts.min(0), pts.max(0)
    centre, size = 0.5 * (lo + hi), max(float((hi - lo).max()), 1e-300)
    a, b = (uv[ring[:, 0]] - centre) / size, (uv[ring[:, 1]] - centre) / size
    c0 = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    gx, gy = a[:, 1] - b[:, 1], b[:, 0] - a[:, 0]
    # sign * (c0 + gx x + gy y) >= t   <=>   -sign gx x - sign gy y + t <= sign c0
    a_ub = np.column_stack([-sign * gx, -sign * gy, np.ones(len(ring))])
    box = ((hi - lo) / size) / 2
    res = linprog(np.array([0.0, 0.0, -1.0]), A_ub=a_ub, b_ub=sign * c0,
                  bounds=[(-box[0], box[0]), (-box[1], box[1]), (None, cap / size**2)], method="highs")  # fmt: skip
    if res.status != 0:
        return None
    x = centre + res.x[:2] * size
    area = (uv[ring[:, 0]] - x)[:, 0] * (uv[ring[:, 1]] - x)[:, 1] - (uv[ring[:, 0]] - x)[:, 1] * (uv[ring[:, 1]] - x)[:, 0]
    return x if (sign * area > 0).all() else None


def untangle(uv: np.ndarray, faces: np.ndarray, fixed: np.ndarray, max_sweeps: int = 10) -> np.ndarray:
    """Remove folded (or collapsed) triangles of a chart by moving their vertices, one at a
    time, to where their smallest triangle is largest (a linear programme per vertex).

    LSCM folds only a handful of triangles in tight concave creases (finger and toe webs,
    the corners of the lips, next to a cut); everything else is left untouched.
    Args: uv (N, 2); faces (F, 3) over it; fixed (N,) bool vertices never moved (pins).
    Returns a new (N, 2) array.
    """
    uv = uv.copy()
    area = signed_uv_area(uv[faces])
    sign = 1.0 if (area > 0).sum() >= (area < 0).sum() else -1.0
    cap = float(np.median(np.abs(area)))
    incident: dict[int, list[tuple[int, int]]] = {}
    for a, b, c in faces:
        for x, y, z in ((a, b, c), (b, c, a), (c, a, b)):
            incident.setdefault(int(x), []).append((int(y), int(z)))
    for _ in range(max_sweeps):
        bad = signed_uv_area(uv[faces]) * sign <= 0
        if not bad.any():
            break
        for vtx in np.unique(faces[bad]):
            if fixed[vtx]:
                continue
            pos = _best_position(uv, np.array(incident[int(vtx)]), sign, cap)
            if pos is not None:
                uv[vtx] = pos
    return uv


def _coverage(tri: np.ndarray, resolution: int) -> np.ndarray:
    """(R*R,) int32: how many triangles (T, 3, 2) in pixel units cover each pixel centre.
    Triangles are binned by bounding-box width and height (powers of two) and tested
    against a tile of that size at once."""
    count = np.zeros(resolution * resolution, dtype=np.int32)
    lo = np.floor(tri.min(1)).astype(np.int64)
    size = np.maximum(np.ceil(tri.max(1)).astype(np.int64) - lo, 1)
    bins = np.ceil(np.log2(size)).astype(np.int64)  # (T, 2)
    for bx, by in np.unique(bins, axis=0):
        tx, ty = 1 << int(bx), 1 << int(by)
        idx = np.flatnonzero((bins[:, 0] == bx) & (bins[:, 1] == by))
        oy, ox = (g.ravel() for g in np.mgrid[0:ty, 0:tx])
        for chunk in np.array_split(idx, len(idx) * tx * ty // 2_000_000 + 1):
            px, py = lo[chunk, 0, None] + ox[None], lo[chunk, 1, None] + oy[None]
            a, b, c = (tri[chunk, k][:, :, None] for k in range(3))
            den = (b[:, 1] - c[:, 1]) * (a[:, 0] - c[:, 0]) + (c[:, 0] - b[:, 0]) * (a[:, 1] - c[:, 1])
            den = np.where(den == 0, np.inf, den)
            x, y = px + 0.5 - c[:, 0], py + 0.5 - c[:, 1]
            l1 = ((b[:, 1] - c[:, 1]) * x + (c[:, 0] - b[:, 0]) * y) / den
            l2 = ((c[:, 1] - a[:, 1]) * x + (a[:, 0] - c[:, 0]) * y) / den
            inside = (l1 > 0) & (l2 > 0) & (l1 + l2 < 1) & (px >= 0) & (py >= 0) & (px < resolution) & (py < resolution)
            np.add.at(count, (py * resolution + px)[inside], 1)
    return count


def uv_overlap_fraction(corner_uv: np.ndarray, resolution: int = 256) -> float:
    """Share of a chart's area covered twice or more: (F, 3, 2) uv in [0, 1] rasterized at
    ``resolution``^2 pixel centres (0 for a one-to-one chart, up to pixel sampling)."""
    if len(corner_uv) == 0:
        return 0.0
    count = _coverage(np.asarray(corner_uv, np.float64) * resolution, resolution)
    covered = int((count > 0).sum())
    return float((count > 1).sum() / covered) if covered else 0.0
