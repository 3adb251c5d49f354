"""The 58-joint skeleton: names, parents and the index tables built on them.

World frame of the template and of every pose mocagen writes: metres, **Y up**,
the body faces **+Z**, the person's left is **+X** (SMPL's convention). Every
joint's rest frame is world-aligned (as in SMPL), so ``theta[:, j]`` is the
axis-angle rotation of joint ``j`` relative to its parent, in world axes at rest.

Joint 0 ``root`` sits on the ground plane (y = 0) under the pelvis; it carries the
global translation and heading. Parents come before children (``PARENTS[i] < i``).
"""

from __future__ import annotations

import numpy as np

_SIDE_JOINTS = ["hip", "knee", "ankle", "foot", "collar", "shoulder", "elbow", "wrist", "hand"]
_FINGERS = [
    ("thumb1", "wrist"), ("thumb2", "thumb1"), ("thumb3", "thumb2"),
    ("index1", "wrist"), ("index2", "index1"), ("index3", "index2"),
    ("middle2", "hand"), ("middle3", "middle2"),
    ("ring1", "wrist"), ("ring2", "ring1"), ("ring3", "ring2"),
    ("pinky1", "wrist"), ("pinky2", "pinky1"), ("pinky3", "pinky2"),
]  # fmt: skip

# (name, parent name); order fixes the joint indices.
_JOINTS: list[tuple[str, str | None]] = [
    ("root", None),
    ("pelvis", "root"),
    ("left_hip", "pelvis"), ("right_hip", "pelvis"),
    ("spine1", "pelvis"),
    ("left_knee", "left_hip"), ("right_knee", "right_hip"),
    ("spine2", "spine1"),
    ("left_ankle", "left_knee"), ("right_ankle", "right_knee"),
    ("spine3", "spine2"),
    ("left_foot", "left_ankle"), ("right_foot", "right_ankle"),
    ("spine4", "spine3"),
    ("spine5", "spine4"),
    ("neck", "spine5"),
    ("left_collar", "spine5"), ("right_collar", "spine5"),
    ("neck2", "neck"),
    ("neck3", "neck2"),
    ("head", "neck3"),
    ("head_top", "head"),
    ("left_shoulder", "left_collar"), ("right_shoulder", "right_collar"),
    ("left_elbow", "left_shoulder"), ("right_elbow", "right_shoulder"),
    ("left_wrist", "left_elbow"), ("right_wrist", "right_elbow"),
    ("left_hand", "left_wrist"), ("right_hand", "right_wrist"),
] + [
    (f"{side}_{name}", f"{side}_{parent}") for side in ("left", "right") for name, parent in _FINGERS
]  # fmt: skip

JOINT_NAMES: tuple[str, ...] = tuple(name for name, _ in _JOINTS)
NUM_JOINTS = len(JOINT_NAMES)
JOINT_INDEX: dict[str, int] = {name: i for i, name in enumerate(JOINT_NAMES)}
PARENTS: np.ndarray = np.array(
    [-1 if parent is None else JOINT_INDEX[parent] for _, parent in _JOINTS], dtype=np.int64
)

# SMPL-24 order (../shared/docs/CONVENTIONS.md) -> our joint indices.
SMPL24_NAMES = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
    "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck",
    "left_collar", "right_collar", "head", "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hand", "right_hand",
)  # fmt: skip
SMPL24_INDEX: np.ndarray = np.array([JOINT_INDEX[n] for n in SMPL24_NAMES], dtype=np.int64)


def _flip_permutation() -> np.ndarray:
    perm = np.arange(NUM_JOINTS)
    for i, name in enumerate(JOINT_NAMES):
        for a, b in (("left_", "right_"), ("right_", "left_")):
            if name.startswith(a):
                perm[i] = JOINT_INDEX[b + name[len(a):]]
    return perm


# Joint i of a horizontally mirrored body is joint FLIP_PERMUTATION[i] of the original.
FLIP_PERMUTATION: np.ndarray = _flip_permutation()

assert NUM_JOINTS == 58 and all(PARENTS[i] < i for i in range(NUM_JOINTS))  # import-time invariant
