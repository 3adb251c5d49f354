"""numpy forward kinematics and linear blend skinning on the 58-joint template.

``pose_body(template, theta, beta, root_translation) -> PosedBody``:
theta (T, 58, 3) axis-angle local rotations in world-aligned rest frames,
beta (B,) shape coefficients, root_translation (T, 3) metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mocagen.body.rotations import axis_angle_to_matrix
from mocagen.body.template import Template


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


def skin_vertices(weights: sp.csr_matrix, rest_vertices: np.ndarray, world: np.ndarray, rest_joints: np.ndarray) -> np.ndarray:
    """Linear blend skinning.

    Args:
        weights: (V, J) sparse; rest_vertices (V, 3); world (T, J, 4, 4) from forward_kinematics;
        rest_joints (J, 3).
    Returns:
        (T, V, 3) float32.
    """
    T, J = world.shape[:2]
    # 1. Skinning transforms A_j = G_j @ T(-rest_j): rotation R_j, translation t_j - R_j rest_j.
    R = world[..., :3, :3]
    t = world[..., :3, 3] - np.einsum("tjab,jb->tja", R, rest_joints)
    A = np.concatenate([R, t[..., None]], axis=-1).reshape(T, J, 12)  # (T, J, 12)
    # 2. Blend per vertex: (V, J) @ (J, T*12) -> (V, T, 3, 4) in one sparse product.
    blended = (weights @ A.transpose(1, 0, 2).reshape(J, T * 12)).reshape(-1, T, 3, 4)
    v = rest_vertices.astype(np.float64)
    out = np.einsum("vtab,vb->tva", blended[..., :3], v) + blended[..., 3].transpose(1, 0, 2)
    return out.astype(np.float32)


def pose_body(
    template: Template,
    theta: np.ndarray,
    beta: np.ndarray | None = None,
    root_translation: np.ndarray | None = None,
) -> PosedBody:
    """Pose and skin the template.

    Args:
        theta: (T, 58, 3) or (58, 3) axis-angle local rotations.
        beta: (B,) shape coefficients (B <= 50) or None for the mean body.
        root_translation: (T, 3) metres, or None for zeros.
    """
    theta = np.asarray(theta, dtype=np.float64)
    if theta.ndim == 2:
        theta = theta[None]
    T = theta.shape[0]
    trans = np.zeros((T, 3)) if root_translation is None else np.asarray(root_translation, np.float64).reshape(T, 3)
    rest_v = template.shaped_vertices(beta)
    rest_j = template.rest_joints(beta)
    world = forward_kinematics(axis_angle_to_matrix(theta), rest_j, template.parents, trans)
    verts = skin_vertices(template.skin_matrix, rest_v, world, rest_j)
    return PosedBody(vertices=verts, joints=world[..., :3, 3].astype(np.float32), transforms=world.astype(np.float32))
