"""Joint offsets for training bodies: the recipe's ``sampling.pose_offsets``.

Real mocap rigs differ in how they hold the joints that a capture barely constrains: where
the neck bends against the chest, the roll of the upper arm, the wrist and the hand. The
retargeter follows each rig (docs/retarget.md), so a corpus carries its rigs' habits at
those joints, and a model trained on CMU's and Bandai's rigs reads a Mixamo wrist or neck as
the mean pose. ``pose_offsets`` adds to every (sequence, body) of the train split one
constant rotation per joint of ``OFFSET_JOINTS``, drawn from ``derive_rng(seed,
"pose_offsets", sequence id, identity id)``: swing about the two axes across the joint's rest
bone and twist about the bone, each uniform in +-``scale`` x the joint's range. The rotation
is applied in the joint's own frame (``R <- R @ offset``), so the bone above keeps its
direction and only the joint's child turns. The test split is left as retargeted: it is the
motion a model is measured on.

The frames are rendered from the offset pose and it is the pose stored: pixels and labels
agree as for any other frame (``mocagen validate``). The legs are untouched, so the
grounding is the clip's.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from mocagen.sampling.split import derive_rng

# joint: (swing, twist) half-ranges in degrees at scale 1. The twist of the shoulder turns
# the forearm about the upper arm (the elbow's plane), that of the wrist the hand about the
# forearm; the neck and head swing (nod, tilt) more than they twist.
OFFSET_JOINTS: dict[str, tuple[float, float]] = {
    "neck": (20.0, 10.0),
    "head": (20.0, 25.0),
    "left_collar": (8.0, 0.0),
    "right_collar": (8.0, 0.0),
    "left_shoulder": (0.0, 30.0),
    "right_shoulder": (0.0, 30.0),
    "left_wrist": (30.0, 30.0),
    "right_wrist": (30.0, 30.0),
    "left_hand": (25.0, 0.0),
    "right_hand": (25.0, 0.0),
}


def _bone_frames(template: Any) -> dict[int, np.ndarray]:
    """joint index -> (3, 3) rows: the two swing axes and the rest bone (to its first child)."""
    names = list(template.joint_names)
    parents = np.asarray(template.parents)
    rest = np.asarray(template.rest_joints(None), dtype=np.float64)
    out = {}
    for name in OFFSET_JOINTS:
        j = names.index(name)
        child = int(np.flatnonzero(parents == j)[0])
        a = rest[child] - rest[j]
        a /= np.linalg.norm(a)
        e1 = np.cross(a, [0.0, 0.0, 1.0] if abs(a[2]) < 0.9 else [1.0, 0.0, 0.0])
        e1 /= np.linalg.norm(e1)
        out[j] = np.stack([e1, np.cross(a, e1), a])
    return out


def draw_offsets(template: Any, scale: float, seed: int, sequence_id: str, identity_id: str) -> dict[int, np.ndarray]:
    """joint index -> (3,) axis-angle offset of one (sequence, body), radians."""
    rng = derive_rng(seed, "pose_offsets", sequence_id, identity_id)
    out = {}
    for j, frame in _bone_frames(template).items():
        swing, twist = OFFSET_JOINTS[template.joint_names[j]]
        u = rng.uniform(-1.0, 1.0, 3) * scale * np.array([swing, swing, twist])
        out[j] = np.radians(u) @ frame
    return out


def offset_theta(theta: np.ndarray, offsets: dict[int, np.ndarray]) -> np.ndarray:
    """theta (T, J, 3) axis-angle -> the same with ``R_j <- R_j @ exp(offset_j)``."""
    out = np.array(theta, dtype=np.float64, copy=True)
    for j, rv in offsets.items():
        out[:, j] = (Rotation.from_rotvec(out[:, j]) * Rotation.from_rotvec(rv)).as_rotvec()
    return out.astype(theta.dtype)


def apply_pose_offsets(motion: Any, template: Any, scale: float, seed: int, sequence_id: str,
                       identity_id: str) -> Any:  # fmt: skip
    """``motion`` (a mocagen.motion.clip.RetargetedClip) with one (sequence, body)'s offsets, a
    copy with only its theta changed; ``motion`` itself when scale is 0."""
    if scale <= 0.0:
        return motion
    return replace(motion, theta=offset_theta(motion.theta, draw_offsets(template, scale, seed, sequence_id, identity_id)))


__all__ = ["OFFSET_JOINTS", "apply_pose_offsets", "draw_offsets", "offset_theta"]
