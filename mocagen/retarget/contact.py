"""Foot contacts: keep a template foot on the ground where the source foot is.

Direction matching alone cannot: with the template's own thigh/shin/foot lengths a
foot the source plants can hang several centimetres above the floor (measured 9.7 cm
in a Bandai dance squat). Where the source foot is within ``CONTACT_FULL_M`` of its
lowest height (fading out by ``CONTACT_FADE_M``), a two-bone IK on hip and knee moves
the ankle vertically by the height error; the knee stays in its bend plane and the
foot keeps its world orientation.
"""

from __future__ import annotations

import numpy as np

from mocagen.body.lbs import forward_kinematics
from mocagen.body.skeleton import JOINT_INDEX, PARENTS
from mocagen.retarget.solve import swing, unit

CONTACT_FULL_M = 0.01
CONTACT_FADE_M = 0.03
# Height errors up to this are left alone: near a straight knee 5 mm already costs ~6 deg.
TOLERANCE_M = 0.006
_FOOT = {side: (f"{side}_ankle", f"{side}_foot") for side in ("left", "right")}


def local_from_world(G: np.ndarray) -> np.ndarray:
    """World rotations (T, 58, 3, 3) -> local rotations (root keeps its world rotation)."""
    local = np.empty_like(G)
    local[:, 0] = G[:, 0]
    local[:, 1:] = np.swapaxes(G[:, PARENTS[1:]], -1, -2) @ G[:, 1:]
    return local


def foot_height(world_y: np.ndarray, rest: np.ndarray, names: list[str]) -> np.ndarray:
    """Lowest point of a foot (T,): min over its joints of height minus rest height."""
    ids = [JOINT_INDEX[n] for n in names]
    return np.min(world_y[:, ids] - rest[ids, 1], axis=1)


def _two_bone(H: np.ndarray, K: np.ndarray, A: np.ndarray, A_new: np.ndarray, bend: np.ndarray):  # type: ignore[no-untyped-def]
    """New knee position for hip H, knee K, ankle A (T, 3) reaching A_new; returns (K_new, A_reach)."""
    L1 = np.linalg.norm(K - H, axis=-1)
    L2 = np.linalg.norm(A - K, axis=-1)
    to = A_new - H
    d = np.clip(np.linalg.norm(to, axis=-1), np.abs(L1 - L2) + 1e-6, L1 + L2 - 1e-6)
    e = unit(to)
    # 1. keep the knee on its side of the hip-ankle line (old bend direction, else the hinge axis)
    perp = (K - H) - np.sum((K - H) * e, -1, keepdims=True) * e
    fallback = unit(np.cross(bend, e))
    f = np.where(np.linalg.norm(perp, axis=-1, keepdims=True) > 1e-6, unit(perp), fallback)
    cos_a = np.clip((L1**2 + d**2 - L2**2) / (2 * L1 * d), -1.0, 1.0)
    K_new = H + L1[:, None] * (cos_a[:, None] * e + np.sqrt(1 - cos_a**2)[:, None] * f)
    return K_new, H + d[:, None] * e


def plant_feet(G: np.ndarray, trans: np.ndarray, rest: np.ndarray, src_heights: dict[str, np.ndarray],
               scale: float) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """World rotations G (T, 58, 3, 3) with hips/knees bent, and root translation (T, 3)
    lowered where needed, so that contact feet touch the ground.

    trans: (T, 3) root translation; src_heights: foot joint -> (T,) source height above its
    clip minimum (metres, source scale); scale: template / source leg length.
    """
    world = forward_kinematics(local_from_world(G), rest, PARENTS, trans)
    pos = world[..., :3, 3]
    G = G.copy()
    # 1. Height error of each contact foot (> 0: floating), weighted by contact strength.
    errors = {}
    heights: list[np.ndarray] = []
    for side, joints in _FOOT.items():
        names = [n for n in joints if n in src_heights]
        if not names or f"{side}_ankle" not in names:
            continue
        h_src = np.min(np.stack([src_heights[n] for n in names]), axis=0) * scale
        weight = np.clip((CONTACT_FADE_M - h_src) / (CONTACT_FADE_M - CONTACT_FULL_M), 0.0, 1.0)
        errors[side] = (foot_height(pos[..., 1], rest, names) - h_src, weight)
        heights.append(h_src)
    if not errors:
        return G, trans
    # 2. Lower the body until no contact foot floats beyond the tolerance (a leg cannot
    #    stretch, but it can always bend), then bend each leg to its error.
    drop = np.max(np.stack([w * np.maximum(e - TOLERANCE_M, 0.0) for e, w in errors.values()]), axis=0)
    trans = trans.copy()
    trans[:, 1] -= drop
    pos = pos - drop[:, None, None] * np.array([0.0, 1.0, 0.0])
    for (side, (err, weight)), h_src in zip(errors.items(), heights, strict=True):
        err = err - drop
        delta = np.sign(err) * np.maximum(np.abs(err) - TOLERANCE_M, 0.0) * weight
        # a foot the drop pushed through the floor is bent back up to it
        delta = np.minimum(delta, err + h_src)
        frames = np.flatnonzero(np.abs(delta) > 1e-5)
        if frames.size == 0:
            continue
        hip, knee, ankle = (JOINT_INDEX[f"{side}_{n}"] for n in ("hip", "knee", "ankle"))
        H, K, A = pos[frames, hip], pos[frames, knee], pos[frames, ankle]
        A_goal = A - delta[frames, None] * np.array([0.0, 1.0, 0.0])
        K_new, A_new = _two_bone(H, K, A, A_goal, G[frames, hip][..., :, 0])
        G[frames, hip] = swing(K - H, K_new - H) @ G[frames, hip]
        G[frames, knee] = swing(A - K, A_new - K_new) @ G[frames, knee]
    return G, trans
