"""Linear regressors from vertices: the joint regressor (SMPL's J_regressor idea) and
the LSP-14 / COCO-17 keypoint regressors."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from mocagen.body.skeleton import JOINT_INDEX, NUM_JOINTS, PARENTS

# Candidate vertices for a joint: skinned to the joint or its parent, within this radius.
_RADIUS_M = {"finger": 0.02, "default": 0.09}
_MAX_CANDIDATES = 400


def _candidates(mean_vertices: np.ndarray, skin_weights: np.ndarray, joint: int, position: np.ndarray) -> np.ndarray:
    name = [n for n, i in JOINT_INDEX.items() if i == joint][0]
    fingerish = any(k in name for k in ("thumb", "index", "middle", "ring", "pinky", "hand"))
    radius = _RADIUS_M["finger" if fingerish else "default"]
    related = [joint] + ([int(PARENTS[joint])] if PARENTS[joint] > 0 else [])
    skinned = skin_weights[:, related].sum(axis=1) > 0.05
    dist = np.linalg.norm(mean_vertices - position, axis=1)
    # Deep joints (pelvis, spine) lie far inside the surface: widen the radius until the
    # candidates surround the joint rather than sit on its nearest side.
    radius = max(radius, 2.2 * float(dist[skinned].min())) if skinned.any() else radius
    idx = np.flatnonzero(skinned & (dist < radius))
    if idx.size < 8:  # tiny joints: fall back to the nearest skinned vertices
        idx = np.flatnonzero(skinned)
        idx = idx[np.argsort(dist[idx])[:32]]
    return idx[np.argsort(dist[idx])[:_MAX_CANDIDATES]]


def _ridge_sum_to_one(A: np.ndarray, b: np.ndarray, rel_ridge: float = 1e-4) -> np.ndarray:
    """argmin ||A w - b||^2 + alpha ||w||^2 subject to sum(w) = 1, via the KKT system.
    (Non-negative least squares was tried first: it cannot follow the deep spine joints,
    48 mm held-out error against 2 mm here.)"""
    n = A.shape[1]
    H = A.T @ A
    alpha = rel_ridge * np.trace(H) / n
    K = np.zeros((n + 1, n + 1))
    K[:n, :n] = H + alpha * np.eye(n)
    K[:n, n] = K[n, :n] = 1.0
    rhs = np.concatenate([A.T @ b, [1.0]])
    return np.linalg.solve(K, rhs)[:n]


def fit_joint_regressor(vertices: np.ndarray, joints: np.ndarray, skin_weights: np.ndarray, fixed_rows: dict[int, np.ndarray]) -> sp.csr_matrix:
    """Sum-to-one (ridge-regularized) vertex weights per joint, fitted across bodies.

    Args:
        vertices: (N, V, 3) rest bodies; joints: (N, 58, 3) their true rest joints;
        skin_weights: (V, 58); fixed_rows: joint -> (V,) row used as given (root, head top).
    Returns:
        (58, V) CSR with rows summing to 1 (translation-equivariant), or the fixed rows.
    """
    N, V, _ = vertices.shape
    mean_v = vertices.mean(0)
    rows, cols, vals = [], [], []
    for j in range(NUM_JOINTS):
        if j in fixed_rows:
            nz = np.flatnonzero(fixed_rows[j])
            rows += [j] * nz.size
            cols += nz.tolist()
            vals += fixed_rows[j][nz].tolist()
            continue
        idx = _candidates(mean_v, skin_weights, j, joints[:, j].mean(0))
        # 1. Stack x, y, z of every body, relative to the mean joint for conditioning.
        A = (vertices[:, idx, :] - joints[:, j].mean(0)).transpose(0, 2, 1).reshape(N * 3, idx.size)
        b = (joints[:, j] - joints[:, j].mean(0)).reshape(N * 3)
        w = _ridge_sum_to_one(A.astype(np.float64), b.astype(np.float64))
        keep = np.abs(w) > 1e-7
        rows += [j] * int(keep.sum())
        cols += idx[keep].tolist()
        vals += w[keep].tolist()
    return sp.csr_matrix((vals, (rows, cols)), shape=(NUM_JOINTS, V))


def regressor_error_mm(reg: sp.csr_matrix, vertices: np.ndarray, joints: np.ndarray) -> tuple[float, float]:
    """Mean and max joint error (mm) of ``reg`` on (N, V, 3) bodies with true joints (N, 58, 3)."""
    pred = np.stack([reg @ v for v in vertices.astype(np.float64)])
    err = np.linalg.norm(pred - joints, axis=-1) * 1000.0
    return float(err.mean()), float(err.max())


LSP14_JOINTS = (
    "right_ankle", "right_knee", "right_hip", "left_hip", "left_knee", "left_ankle",
    "right_wrist", "right_elbow", "right_shoulder", "left_shoulder", "left_elbow", "left_wrist",
    "neck", "head_top",
)  # fmt: skip
COCO17_NAMES = (
    "nose", "left_eye", "right_eye", "left_ear", "right_ear", "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hip", "right_hip",
    "left_knee", "right_knee", "left_ankle", "right_ankle",
)  # fmt: skip


def _vertex_row(V: int, idx: np.ndarray) -> np.ndarray:
    row = np.zeros(V)
    row[idx] = 1.0 / len(idx)
    return row


def face_landmark_vertices(mean_vertices: np.ndarray, head_mask: np.ndarray, eye_centres: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Vertex sets of the face keypoints COCO has and the skeleton lacks.

    nose: the 3 most forward (+z) head vertices near x = 0; eyes: the 3 most forward vertices
    within 1.2 cm (x, y) of each eyeball centre; ears: the 3 most lateral head vertices
    within 3 cm of eye height, behind the eyes.
    """
    v = mean_vertices
    head = np.flatnonzero(head_mask)
    out: dict[str, np.ndarray] = {}
    mid = head[np.abs(v[head, 0]) < 0.01]
    out["nose"] = mid[np.argsort(-v[mid, 2])[:3]]
    for side, c in eye_centres.items():
        near = head[np.linalg.norm(v[head, :2] - c[:2], axis=1) < 0.012]
        out[f"{side}_eye"] = near[np.argsort(-v[near, 2])[:3]]
        sign = 1.0 if side == "left" else -1.0
        band = head[(np.abs(v[head, 1] - c[1]) < 0.03) & (v[head, 2] < c[2] - 0.03)]
        out[f"{side}_ear"] = band[np.argsort(-sign * v[band, 0])[:3]]
    return out


def keypoint_regressors(joint_reg: sp.csr_matrix, face_vertices: dict[str, np.ndarray]) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """(14, V) LSP and (17, V) COCO regressors over posed vertices."""
    V = joint_reg.shape[1]
    lsp = sp.vstack([joint_reg[JOINT_INDEX[n]] for n in LSP14_JOINTS]).tocsr()
    coco_rows = [
        sp.csr_matrix(_vertex_row(V, face_vertices[n])) if n in face_vertices else joint_reg[JOINT_INDEX[n]]
        for n in COCO17_NAMES
    ]
    return lsp, sp.vstack(coco_rows).tocsr()
