"""Test helpers: a synthetic capsule body with DensePose parts and UVs, and a slow
pure-numpy reference rasterizer to hold the GL renderer against."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import trimesh

from mocagen.geometry.projection import project

# joint name -> world position (T-pose, Y up, facing +Z, person's left = +X)
JOINTS = {
    "root": (0.0, 0.0, 0.0), "pelvis": (0.0, 0.95, 0.0), "neck": (0.0, 1.48, 0.0),
    "head": (0.0, 1.62, 0.0), "head_top": (0.0, 1.75, 0.0),
    "l_shoulder": (0.2, 1.42, 0.0), "l_elbow": (0.46, 1.42, 0.0), "l_wrist": (0.7, 1.42, 0.0), "l_hand": (0.78, 1.42, 0.0),
    "r_shoulder": (-0.2, 1.42, 0.0), "r_elbow": (-0.46, 1.42, 0.0), "r_wrist": (-0.7, 1.42, 0.0), "r_hand": (-0.78, 1.42, 0.0),
    "l_hip": (0.1, 0.9, 0.0), "l_knee": (0.1, 0.5, 0.0), "l_ankle": (0.1, 0.1, 0.0), "l_toe": (0.1, 0.05, 0.15),
    "r_hip": (-0.1, 0.9, 0.0), "r_knee": (-0.1, 0.5, 0.0), "r_ankle": (-0.1, 0.1, 0.0), "r_toe": (-0.1, 0.05, 0.15),
}  # fmt: skip
JOINT_NAMES = tuple(JOINTS)
# (from joint, to joint, radius m, front part, back part) in DensePose numbering
SEGMENTS = [
    ("pelvis", "neck", 0.15, 1, 2), ("neck", "head_top", 0.1, 23, 24),
    ("l_shoulder", "l_elbow", 0.05, 15, 17), ("l_elbow", "l_wrist", 0.045, 19, 21), ("l_wrist", "l_hand", 0.04, 4, 4),
    ("r_shoulder", "r_elbow", 0.05, 16, 18), ("r_elbow", "r_wrist", 0.045, 20, 22), ("r_wrist", "r_hand", 0.04, 3, 3),
    ("l_hip", "l_knee", 0.07, 8, 10), ("l_knee", "l_ankle", 0.055, 12, 14), ("l_ankle", "l_toe", 0.045, 5, 5),
    ("r_hip", "r_knee", 0.07, 7, 9), ("r_knee", "r_ankle", 0.055, 11, 13), ("r_ankle", "r_toe", 0.045, 6, 6),
]  # fmt: skip


@dataclass
class FakeBody:
    vertices: np.ndarray  # (V, 3) float32
    faces: np.ndarray  # (F, 3) int32, CCW from outside
    face_parts: np.ndarray  # (F,) uint8
    corner_uv: np.ndarray  # (F, 3, 2) float32
    joints: np.ndarray  # (J, 3) float64
    part_sets: list[frozenset[int]]  # allowed parts per joint


def _capsule(a: np.ndarray, b: np.ndarray, radius: float, count: int) -> trimesh.Trimesh:
    axis = b - a
    length = float(np.linalg.norm(axis))
    cap = trimesh.creation.capsule(height=length, radius=radius, count=[count, count])
    z = axis / length
    helper = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    T[:3, 3] = a
    cap.apply_transform(T)
    return cap


def make_fake_body(count: int = 24) -> FakeBody:
    """A closed capsule body, ~count^2 faces per segment; each segment has a front and a
    back part (split by the face normal's z) with UVs linear in position (no seams)."""
    verts, faces, parts, uvs = [], [], [], []
    offset = 0
    for a_name, b_name, r, front, back in SEGMENTS:
        a, b = np.array(JOINTS[a_name]), np.array(JOINTS[b_name])
        cap = _capsule(a, b, r, count)
        tri = cap.vertices[cap.faces]
        p = np.where(cap.face_normals[:, 2] >= 0, front, back)
        lo, hi = cap.vertices.min(0), cap.vertices.max(0)
        rel = (tri - lo) / np.maximum(hi - lo, 1e-9)
        uv = np.stack([0.1 + 0.8 * rel[..., 0] * 0.5 + 0.4 * rel[..., 2], 0.05 + 0.9 * rel[..., 1]], axis=-1)
        verts.append(cap.vertices)
        faces.append(cap.faces + offset)
        parts.append(p)
        uvs.append(np.clip(uv, 0, 1))
        offset += len(cap.vertices)
    joints = np.array([JOINTS[n] for n in JOINT_NAMES])
    part_sets = []
    for n in JOINT_NAMES:
        s = set()
        for a_name, b_name, _, front, back in SEGMENTS:
            if n in (a_name, b_name):
                s |= {front, back}
        if n == "pelvis":
            s |= {7, 8, 9, 10, 1, 2}
        if n.endswith("shoulder"):
            s |= {1, 2}
        if n.endswith("hip"):
            s |= {1, 2}
        part_sets.append(frozenset(s))
    return FakeBody(
        vertices=np.concatenate(verts).astype(np.float32), faces=np.concatenate(faces).astype(np.int32),
        face_parts=np.concatenate(parts).astype(np.uint8), corner_uv=np.concatenate(uvs).astype(np.float32),
        joints=joints, part_sets=part_sets,
    )  # fmt: skip


def rasterize_reference(
    vertices: np.ndarray, faces: np.ndarray, face_parts: np.ndarray, corner_uv: np.ndarray,
    K: np.ndarray, R: np.ndarray, t: np.ndarray, width: int, height: int, projection: str = "perspective",
) -> dict[str, np.ndarray]:  # fmt: skip
    """Slow, obvious rasterizer: pixel centres inside a front-facing triangle, nearest z wins.

    Returns I (H, W) uint8, U, V (H, W) float64 in [0, 1], z (H, W) float64 (0 background),
    face (H, W) int64 (-1 background).
    """
    uv, z = project(vertices, K, R, t, projection)
    tri, tz = uv[faces], z[faces]  # (F, 3, 2), (F, 3)
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    area = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    # Image y points down: a face seen from outside (CCW) has negative signed area here.
    keep = np.flatnonzero((area < 0) & (tz > 0).all(1))
    c0 = np.clip(np.ceil(tri[keep, :, 0].min(1)), 0, width).astype(np.int64)
    c1 = np.clip(np.floor(tri[keep, :, 0].max(1)), -1, width - 1).astype(np.int64)
    r0 = np.clip(np.ceil(tri[keep, :, 1].min(1)), 0, height).astype(np.int64)
    r1 = np.clip(np.floor(tri[keep, :, 1].max(1)), -1, height - 1).astype(np.int64)
    nx, ny = np.maximum(c1 - c0 + 1, 0), np.maximum(r1 - r0 + 1, 0)
    counts = nx * ny
    f = np.repeat(np.arange(keep.size), counts)
    local = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    col, row = c0[f] + local % nx[f], r0[f] + local // nx[f]
    fi = keep[f]
    p = np.stack([col, row], axis=1).astype(np.float64)
    A, B, C = tri[fi, 0], tri[fi, 1], tri[fi, 2]

    def edge(p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
        return (p1[:, 0] - p0[:, 0]) * (p[:, 1] - p0[:, 1]) - (p1[:, 1] - p0[:, 1]) * (p[:, 0] - p0[:, 0])

    w = np.stack([edge(B, C), edge(C, A), edge(A, B)], axis=1) / area[fi, None]  # screen barycentrics
    inside = (w >= 0).all(1)
    w, fi, col, row = w[inside], fi[inside], col[inside], row[inside]
    if projection == "orthographic":
        persp = w
        zz = (w * tz[fi]).sum(1)
    else:
        q = w / tz[fi]
        zz = 1.0 / q.sum(1)
        persp = q * zz[:, None]
    pix = row * width + col
    order = np.lexsort((zz, pix))
    first = order[np.r_[True, pix[order][1:] != pix[order][:-1]]]
    out_I = np.zeros(height * width, np.uint8)
    out_U, out_V, out_z = (np.zeros(height * width) for _ in range(3))
    out_f = np.full(height * width, -1, np.int64)
    fu = (persp[first, :, None] * corner_uv[fi[first]]).sum(1)
    out_I[pix[first]] = face_parts[fi[first]]
    out_U[pix[first]], out_V[pix[first]] = fu[:, 0], fu[:, 1]
    out_z[pix[first]] = zz[first]
    out_f[pix[first]] = fi[first]
    shape = (height, width)
    return {"I": out_I.reshape(shape), "U": out_U.reshape(shape), "V": out_V.reshape(shape),
            "z": out_z.reshape(shape), "face": out_f.reshape(shape)}  # fmt: skip


def boundary_band(parts: np.ndarray, depth: np.ndarray | None = None, jump_m: float = 0.01) -> np.ndarray:
    """(H, W) bool: pixels within 1 px of a change of the part index (silhouette or part
    boundary) or, with ``depth``, of an occluding contour (a depth jump > ``jump_m``)
    where which surface a pixel centre on the edge belongs to is a tie rule."""
    k = np.ones((3, 3), np.uint8)
    band = cv2.dilate(parts, k) != cv2.erode(parts, k)
    if depth is not None:
        z = depth.astype(np.float32)
        band |= (cv2.dilate(z, k) - cv2.erode(z, k)) > jump_m
    return band
