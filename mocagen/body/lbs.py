"""numpy forward kinematics and linear blend skinning on the 58-joint template.

``pose_body(template, theta, beta, root_translation) -> PosedBody``:
theta (T, 58, 3) axis-angle local rotations in world-aligned rest frames,
beta (B,) shape coefficients, root_translation (T, 3) metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mocagen.body.template import Template
from mocagen.geometry.rotations import axis_angle_to_matrix


@dataclass
class PosedBody:
    vertices: np.ndarray  # (T, V, 3) float32 world
    joints: np.ndarray  # (T, 58, 3) float32 world
    transforms: np.ndarray  # (T, 58, 4, 4) float32 world transform of each joint


def _depth_levels(parents: np.ndarray) -> list[np.ndarray]:
    depth = np.zeros(len(parents), dtype=np.int64)
    for i, p in enumerate(parents):
        depth[i] = 0 if p < 0 else depth[p] + 1
    return [np.flatnonzero(depth == d) for d in range(depth.max() + 1)]


def forward_kinematics(
    rotmats: np.ndarray, rest_joints: np.ndarray, parents: np.ndarray, root_translation: np.ndarray
) -> np.ndarray:
    """World transforms of every joint.

    Args:
        rotmats: (T, J, 3, 3) local rotations.
        rest_joints: (J, 3) rest joint positions.
        parents: (J,) int, -1 for the root (joint 0).
        root_translation: (T, 3) added to the root's rest position.
    Returns:
        (T, J, 4, 4) float64 world transforms G_j, with G_j @ [rest_j, 1] = posed joint j.
        The joint's rotation is G_j[:3, :3]; its position G_j[:3, 3].
    """
    T, J = rotmats.shape[:2]
    rel = np.asarray(rest_joints, np.float64).copy()
    rel[1:] -= rel[parents[1:]]
    local = np.zeros((T, J, 4, 4))
    local[..., :3, :3] = rotmats
    local[..., :3, 3] = rel
    local[..., 3, 3] = 1.0
    local[:, 0, :3, 3] += root_translation
    world = np.empty_like(local)
    # 1. Level by level: every joint of a depth is composed with its parent in one matmul.
    for level, idx in enumerate(_depth_levels(parents)):
        if level == 0:
            world[:, idx] = local[:, idx]
        else:
            world[:, idx] = world[:, parents[idx]] @ local[:, idx]
    return world


def skinning_operator(skin_indices: np.ndarray, skin_weights: np.ndarray, rest_vertices: np.ndarray, num_joints: int) -> sp.csr_matrix:
    """The fused LBS operator of one body: (V, 4J) sparse with row v holding
    ``w_vj * [x_v, y_v, z_v, 1]`` in columns 4j..4j+3, so that posed vertices are
    ``S @ stack_j([R_j^T; t_j])`` for skinning transforms A_j = [R_j | t_j]. Built once per
    body shape (straight into CSR layout, no sort), it makes skinning T frames one sparse
    product with 3T dense columns.

    skin_indices, skin_weights: (V, K) top-K weights; rest_vertices: (V, 3).
    """
    V, K = skin_indices.shape
    keep = skin_weights > 0  # top-K storage pads with zero weights: drop them (3-4x fewer entries)
    hom = np.concatenate([rest_vertices.astype(np.float64), np.ones((V, 1))], axis=1)  # (V, 4)
    rows = np.broadcast_to(np.arange(V)[:, None], (V, K))[keep]  # row-major, so already CSR order
    cols = (4 * skin_indices.astype(np.int64)[keep][:, None] + np.arange(4)).ravel()
    # float32 halves the product's cost; positions stay within 1e-6 m of float64.
    vals = (skin_weights.astype(np.float64)[keep][:, None] * hom[rows]).ravel().astype(np.float32)
    indptr = np.concatenate([[0], np.cumsum(4 * keep.sum(axis=1))])
    return sp.csr_matrix((vals, cols, indptr), shape=(V, 4 * num_joints))


def skin_vertices(operator: sp.csr_matrix, world: np.ndarray, rest_joints: np.ndarray) -> np.ndarray:
    """Linear blend skinning.

    Args:
        operator: (V, 4J) from skinning_operator; world (T, J, 4, 4) from forward_kinematics;
        rest_joints (J, 3).
    Returns:
        (T, V, 3) float32.
    """
    T, J = world.shape[:2]
    # 1. Skinning transforms A_j = G_j @ T(-rest_j): rotation R_j, translation t_j - R_j rest_j.
    R = world[..., :3, :3]
    t = world[..., :3, 3] - np.einsum("tjab,jb->tja", R, rest_joints)
    # 2. Stack [R_j^T; t_j] as (4J, 3T) and apply the fused operator: one sparse product.
    A = np.concatenate([np.swapaxes(R, -1, -2), t[:, :, None, :]], axis=2)  # (T, J, 4, 3)
    A = np.ascontiguousarray(A.transpose(1, 2, 0, 3).reshape(4 * J, 3 * T), dtype=np.float32)
    out = np.asarray(operator @ A, np.float32)  # (V, 3T)
    # (V, T, 3) -> (T, V, 3): OpenCV's blocked transpose of a 3-channel image is exact and
    # ~8x faster than numpy's strided copy (0.025 vs 0.19 ms a frame for 64 frames here).
    import cv2

    return cv2.transpose(out.reshape(-1, T, 3)).reshape(T, -1, 3)


class ShapedBody:
    """One body shape of a template, ready to pose many frames: rest vertices, rest joints
    and the fused skinning operator are computed once (a few ms), then each ``pose`` call
    is FK plus one sparse product."""

    def __init__(self, template: Template, beta: np.ndarray | None = None) -> None:
        self.template = template
        self.rest_vertices = template.shaped_vertices(beta)
        self.rest_joints = template.rest_joints(beta)
        self.operator = skinning_operator(template.skin_indices, template.skin_weights, self.rest_vertices, len(template.parents))

    def world(self, theta: np.ndarray, root_translation: np.ndarray | None = None) -> np.ndarray:
        """(T, 58, 4, 4) float64 joint world transforms (FK only, no skinning)."""
        theta = np.asarray(theta, dtype=np.float64)
        if theta.ndim == 2:
            theta = theta[None]
        T = theta.shape[0]
        trans = np.zeros((T, 3)) if root_translation is None else np.asarray(root_translation, np.float64).reshape(T, 3)
        return forward_kinematics(axis_angle_to_matrix(theta), self.rest_joints, self.template.parents, trans)

    def pose(self, theta: np.ndarray, root_translation: np.ndarray | None = None) -> PosedBody:
        """theta (T, 58, 3) or (58, 3); root_translation (T, 3) or None."""
        world = self.world(theta, root_translation)
        verts = skin_vertices(self.operator, world, self.rest_joints)
        return PosedBody(vertices=verts, joints=world[..., :3, 3].astype(np.float32), transforms=world.astype(np.float32))


def pose_body(
    template: Template,
    theta: np.ndarray,
    beta: np.ndarray | None = None,
    root_translation: np.ndarray | None = None,
) -> PosedBody:
    """Pose and skin the template (for many calls with one shape, use ShapedBody).

    Args:
        theta: (T, 58, 3) or (58, 3) axis-angle local rotations.
        beta: (B,) shape coefficients (B <= 50) or None for the mean body.
        root_translation: (T, 3) metres, or None for zeros.
    """
    return ShapedBody(template, beta).pose(theta, root_translation)
