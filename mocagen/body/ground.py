"""Feet on the ground for every body shape.

Retargeting grounds a clip for the template's mean body. The same joint rotations on
a body with longer or shorter legs then float or sink (up to ~4 cm). ``ground_clip``
fixes the root height of one (clip, body) pair:

1. every frame, the body's lowest sole vertex is moved to the mean body's height
   (the vertical difference of the two, frame by frame: the same foot clearance);
2. contact frames (``contact_frames``: the lowest sole point near the floor and
   nearly still) are then snapped to y = 0, and the correction is interpolated
   linearly between contacts, so a jump or a swing keeps its smooth path;
3. the interpolation can bring a frame between two contacts near enough to the floor
   to count as a contact itself (a body whose step lay just above CONTACT_HEIGHT_M):
   contacts are detected again on the corrected clip and step 2 repeats with them,
   until every frame that is a contact of the result is one that was snapped;
4. in every round, a frame that the interpolation leaves with its lowest sole point under
   the floor (a foot too fast to be a contact, e.g. in a clip's first frames) is raised
   onto it, so no body's sole is below y = 0 on any frame.

``sole_heights`` and ``contact_frames`` are also what ``mocagen validate`` uses to
check grounding from a shard's stored pose, shape and root translation.
"""

from __future__ import annotations

import numpy as np

from mocagen.body.lbs import ShapedBody, skin_vertices
from mocagen.body.skeleton import JOINT_INDEX

SOLE_REST_MAX_M = 0.015  # sole vertices: foot-skinned, at most this high in the rest pose
CONTACT_HEIGHT_M = 0.03  # a contact: the lowest sole point at most this high ...
CONTACT_SPEED_M_S = 0.35  # ... and moving at most this fast (3-D, metres a second)
# A change of what ground_clip gives for the same clip and body bumps it (docs/shards.md,
# "Versions"); the plan hash holds it, so a build made with another grounding is not resumed.
GROUND_VERSION = 2
_FOOT_JOINTS = tuple(JOINT_INDEX[f"{s}_{n}"] for s in ("left", "right") for n in ("ankle", "foot"))


def sole_vertices(template) -> np.ndarray:  # type: ignore[no-untyped-def]
    """(S,) int64 indices of the template's sole vertices: mostly skinned to an ankle or
    foot joint and within SOLE_REST_MAX_M of the floor in the rest pose."""
    w = np.asarray(template.skin_weights)
    dominant = np.asarray(template.skin_indices)[np.arange(len(w)), np.argmax(w, axis=1)]
    low = np.asarray(template.vertices)[:, 1] <= float(np.asarray(template.vertices)[:, 1].min()) + SOLE_REST_MAX_M
    return np.flatnonzero(np.isin(dominant, _FOOT_JOINTS) & low)


def sole_points(body: ShapedBody, soles: np.ndarray, theta: np.ndarray, trans: np.ndarray) -> np.ndarray:
    """(T, 3) float64: the lowest sole vertex of each frame (world metres)."""
    world = body.world(theta, trans)
    pts = skin_vertices(body.operator[soles], world, body.rest_joints)  # (T, S, 3)
    low = np.argmin(pts[..., 1], axis=1)
    return pts[np.arange(len(pts)), low].astype(np.float64)


def contact_frames(points: np.ndarray, fps: float) -> np.ndarray:
    """(T,) bool: frames where the lowest sole point (T, 3) is within CONTACT_HEIGHT_M of
    y = 0 and moves slower than CONTACT_SPEED_M_S (central differences)."""
    p = np.asarray(points, np.float64)
    if len(p) < 2:
        return np.abs(p[:, 1]) <= CONTACT_HEIGHT_M
    speed = np.linalg.norm(np.gradient(p, axis=0), axis=1) * fps
    return (np.abs(p[:, 1]) <= CONTACT_HEIGHT_M) & (speed <= CONTACT_SPEED_M_S)


def ground_clip(body: ShapedBody, mean: ShapedBody, soles: np.ndarray, theta: np.ndarray, trans: np.ndarray,
                fps: float) -> np.ndarray:
    """(T, 3) root translation of ``body`` grounded (see the module docstring); ``mean``
    is the template's mean body (the one retargeting grounded)."""
    trans = np.array(trans, np.float64)
    if len(trans) == 0:
        return trans
    h_mean = sole_points(mean, soles, theta, trans)[:, 1]
    trans[:, 1] -= sole_points(body, soles, theta, trans)[:, 1] - h_mean
    # The lowest sole point moves with the root height one for one, so the corrected
    # heights are h - correction and the posing need not be repeated per round.
    h = sole_points(body, soles, theta, trans)
    frames = np.arange(len(trans))
    snapped = contact_frames(h, fps)
    for _ in range(len(trans) + 1):  # the snapped set only grows: at most T + 1 rounds
        interp = np.zeros(len(trans))
        if snapped.any():
            idx = np.flatnonzero(snapped)
            interp = np.interp(frames, idx, h[idx, 1])
        # step 4: a frame left under the floor is raised onto it (snapped frames are at 0)
        correction = interp + np.minimum(h[:, 1] - interp, 0.0)
        grounded = h - np.stack([np.zeros_like(correction), correction, np.zeros_like(correction)], axis=1)
        new = contact_frames(grounded, fps) & ~snapped
        if not new.any():
            break
        snapped |= new
    trans[:, 1] -= correction
    return trans
