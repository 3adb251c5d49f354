"""Small batched rotation solvers used by the transfer (numpy, float64).

Conventions as mocagen.geometry.rotations: matrices act on column vectors.
"""

from __future__ import annotations

import numpy as np

_EPS = 1e-9


def unit(v: np.ndarray) -> np.ndarray:
    """(..., 3) -> (..., 3) unit vectors (zero stays zero)."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, _EPS)


def swing(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest rotation taking direction a onto direction b. a, b: (..., 3) -> (..., 3, 3).

    Antiparallel pairs turn by pi about an axis perpendicular to a.
    """
    a, b = np.broadcast_arrays(unit(np.asarray(a, np.float64)), unit(np.asarray(b, np.float64)))
    axis = np.cross(a, b)
    s = np.linalg.norm(axis, axis=-1)
    c = np.sum(a * b, axis=-1)
    # 1. Antiparallel: pick any axis perpendicular to a.
    flip = (s < 1e-8) & (c < 0)
    if np.any(flip):
        helper = np.where(np.abs(a[..., :1]) < 0.9, np.array([1.0, 0, 0]), np.array([0, 1.0, 0]))
        perp = unit(np.cross(a, helper))
        axis = np.where(flip[..., None], perp, axis)
        s = np.where(flip, 1.0, s)
    k = axis / np.maximum(s, _EPS)[..., None]
    angle = np.arctan2(np.where(flip, 0.0, s), c)
    angle = np.where(flip, np.pi, angle)
    # 2. Rodrigues with unit axis k.
    K = np.zeros(a.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -k[..., 2], k[..., 1], -k[..., 0]
    K[..., 1, 0], K[..., 2, 0], K[..., 2, 1] = k[..., 2], -k[..., 1], k[..., 0]
    sa, ca = np.sin(angle)[..., None, None], np.cos(angle)[..., None, None]
    return np.eye(3) + sa * K + (1 - ca) * (K @ K)


def wahba(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Rotation R minimizing sum_k w_k |R a_k - b_k|^2.

    a, b: (..., K, 3) direction pairs; w: (K,) weights. Returns (..., 3, 3).
    """
    B = np.einsum("k,...ki,...kj->...ij", np.asarray(w, np.float64), b, a)
    U, _, Vt = np.linalg.svd(B)
    d = np.sign(np.linalg.det(U @ Vt))
    d = np.where(d == 0, 1.0, d)
    D = np.broadcast_to(np.eye(3), U.shape).copy()
    D[..., 2, 2] = d
    return U @ D @ Vt


def mean_rotation(R: np.ndarray) -> np.ndarray:
    """Chordal L2 mean of rotations R: (T, 3, 3) -> (3, 3) (projection of the mean matrix)."""
    M = np.asarray(R, np.float64).mean(axis=0)
    U, _, Vt = np.linalg.svd(M)
    D = np.eye(3)
    D[2, 2] = np.sign(np.linalg.det(U @ Vt)) or 1.0
    return U @ D @ Vt


def yaw_matrix(yaw: np.ndarray) -> np.ndarray:
    """Rotations about +Y by ``yaw`` radians: (...,) -> (..., 3, 3)."""
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.zeros(np.shape(yaw) + (3, 3))
    R[..., 0, 0], R[..., 0, 2], R[..., 1, 1], R[..., 2, 0], R[..., 2, 2] = c, s, 1.0, -s, c
    return R


def heading(R: np.ndarray) -> np.ndarray:
    """Yaw (radians) of the body frames R (..., 3, 3): where their left axis (+X) says
    forward (+Z) points, projected on the ground. 0 = facing +Z."""
    left = R[..., :, 0]
    fwd = np.cross(left, np.array([0.0, 1.0, 0.0]))
    return np.arctan2(fwd[..., 0], fwd[..., 2])
