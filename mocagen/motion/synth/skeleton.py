"""The 25-joint skeleton every generated motion is written on, with Mixamo joint names
(detected as the ``mixamo`` map), and the joint groups the generators drive.

Rest frames are world-aligned, Y up, the body facing +Z, its left on +X; metres.
"""

from __future__ import annotations

import numpy as np

FPS = 30.0
ARM_DIRECTION = np.array([0.5, -0.866, 0.0])  # the left arm hangs 30 deg out from vertical
# (name, parent, rest position in metres); depth-first order.
SKELETON: list[tuple[str, int, tuple[float, float, float]]] = [
    ("Hips", -1, (0.0, 0.889, 0.014)),
    ("LeftUpLeg", 0, (0.105, 0.865, 0.012)), ("LeftLeg", 1, (0.13, 0.45, 0.03)),
    ("LeftFoot", 2, (0.15, 0.075, 0.0)), ("LeftToeBase", 3, (0.16, 0.018, 0.135)),
    ("RightUpLeg", 0, (-0.105, 0.865, 0.012)), ("RightLeg", 5, (-0.13, 0.45, 0.03)),
    ("RightFoot", 6, (-0.15, 0.075, 0.0)), ("RightToeBase", 7, (-0.16, 0.018, 0.135)),
    ("Spine", 0, (0.0, 0.96, 0.0)), ("Spine1", 9, (0.0, 1.10, 0.02)), ("Spine2", 10, (0.0, 1.25, 0.0)),
    ("Neck", 11, (0.0, 1.41, 0.007)), ("Head", 12, (0.0, 1.51, 0.016)), ("HeadTop_End", 13, (0.0, 1.67, 0.016)),
    ("LeftShoulder", 11, (0.03, 1.34, 0.05)), ("LeftArm", 15, (0.17, 1.345, 0.0)),
    ("LeftForeArm", 16, tuple(np.array([0.17, 1.345, 0]) + 0.28 * ARM_DIRECTION)),
    ("LeftHand", 17, tuple(np.array([0.17, 1.345, 0]) + 0.53 * ARM_DIRECTION)),
    ("LeftHandMiddle1", 18, tuple(np.array([0.17, 1.345, 0]) + 0.62 * ARM_DIRECTION)),
    ("RightShoulder", 11, (-0.03, 1.34, 0.05)), ("RightArm", 20, (-0.17, 1.345, 0.0)),
    ("RightForeArm", 21, tuple(np.array([-0.17, 1.345, 0]) + 0.28 * ARM_DIRECTION * [-1, 1, 1])),
    ("RightHand", 22, tuple(np.array([-0.17, 1.345, 0]) + 0.53 * ARM_DIRECTION * [-1, 1, 1])),
    ("RightHandMiddle1", 23, tuple(np.array([-0.17, 1.345, 0]) + 0.62 * ARM_DIRECTION * [-1, 1, 1])),
]  # fmt: skip
NAMES = [n for n, _, _ in SKELETON]
JOINT_INDEX = {n: i for i, n in enumerate(NAMES)}
PARENTS = np.array([p for _, p, _ in SKELETON], dtype=np.int64)
REST = np.array([pos for _, _, pos in SKELETON], dtype=np.float64)  # (25, 3) rest positions, metres
OFFSETS = np.where(PARENTS[:, None] >= 0, REST - REST[np.maximum(PARENTS, 0)], REST)
FOOT_JOINTS = [NAMES.index(n) for n in ("LeftFoot", "LeftToeBase", "RightFoot", "RightToeBase")]
END_SITES = {NAMES.index(n): np.array(v) for n, v in (("LeftToeBase", (0, 0, 0.06)), ("RightToeBase", (0, 0, 0.06)),
             ("HeadTop_End", (0, 0.02, 0)), ("LeftHandMiddle1", (0.03, -0.05, 0)), ("RightHandMiddle1", (-0.03, -0.05, 0)))}  # fmt: skip
ANKLE_Y_M = 0.075  # rest ankle height: a flat foot stands on the ground

SIDES = ("Left", "Right")
SIDE_SIGN = {"Left": 1.0, "Right": -1.0}  # direction of a side along the body's left (+X) axis
# The joints the upper-body layers (resting style, gestures, activities) drive.
UPPER = ["Spine", "Spine1", "Spine2", "Neck", "Head"] + [f"{s}{j}" for s in SIDES for j in ("Shoulder", "Arm", "ForeArm", "Hand")]
