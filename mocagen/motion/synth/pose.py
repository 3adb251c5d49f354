"""Joint angle conventions and human joint limits of the generated motion sets, on the
25-joint skeleton of ``mocagen.motion.synth.skeleton``, and the pose layers they blend.

Angles are degrees ``(x, y, z)`` per joint, written for the LEFT side; a right joint
uses the mirror image (its y and z negated), so one limit table serves both sides.

- ``Hips`` (root): ``R = Ry(y) Rx(x) Rz(z)``; y = heading (free), x = pelvis pitch
  (+ tilts forward), z = roll.
- every other joint: ``R = B Rx(x) Rz(z) Ry(y) B^T`` in its joint frame B: world-aligned
  (B = I) except the arm chain (Arm, ForeArm, Hand), where B = Rz(+-30 deg) puts the
  bone on -Y (the arm hangs 30 deg out at rest). x = flexion (- swings a limb forward,
  + bends the knee, + bends spine / neck / head forward, + points the toes down), z =
  abduction / lateral bend (+ raises the left leg or arm sideways), y = twist about the bone.

z (the middle angle) stays within +-90 deg, so ``joint_angles`` recovers the angles of
any rotation the generator writes uniquely.

A pose layer (``JointAngles``) maps a joint to its (T, 3) left-convention degrees;
``blend`` moves it towards a target, ``add`` adds to it, both under a (T,) weight.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

Range = tuple[float, float]
# joint -> ((x lo, hi), (y lo, hi), (z lo, hi)) degrees, left side.
LIMITS: dict[str, tuple[Range, Range, Range]] = {
    "Hips": ((-25.0, 65.0), (-180.0, 180.0), (-20.0, 20.0)),
    "LeftUpLeg": ((-125.0, 30.0), (-40.0, 45.0), (-20.0, 50.0)),
    "LeftLeg": ((0.0, 150.0), (-1.0, 1.0), (-1.0, 1.0)),
    "LeftFoot": ((-45.0, 55.0), (-25.0, 25.0), (-25.0, 25.0)),
    "LeftToeBase": ((-55.0, 25.0), (-1.0, 1.0), (-1.0, 1.0)),
    "Spine": ((-20.0, 35.0), (-20.0, 20.0), (-15.0, 15.0)),
    "Spine1": ((-15.0, 30.0), (-20.0, 20.0), (-15.0, 15.0)),
    "Spine2": ((-15.0, 30.0), (-20.0, 20.0), (-15.0, 15.0)),
    "Neck": ((-30.0, 35.0), (-35.0, 35.0), (-20.0, 20.0)),
    "Head": ((-35.0, 35.0), (-45.0, 45.0), (-25.0, 25.0)),
    "HeadTop_End": ((-1.0, 1.0), (-1.0, 1.0), (-1.0, 1.0)),
    "LeftShoulder": ((-15.0, 15.0), (-20.0, 20.0), (-10.0, 30.0)),
    "LeftArm": ((-175.0, 60.0), (-90.0, 90.0), (-40.0, 85.0)),
    "LeftForeArm": ((-150.0, 0.0), (-85.0, 85.0), (-1.0, 1.0)),
    "LeftHand": ((-70.0, 70.0), (-20.0, 20.0), (-30.0, 30.0)),
    "LeftHandMiddle1": ((-1.0, 1.0), (-1.0, 1.0), (-1.0, 1.0)),
}
_MIRROR = np.array([1.0, -1.0, -1.0])
JointAngles = dict[str, np.ndarray]  # joint name -> (T, 3) left-convention degrees

_FRAMES = {f"{side}{j}": Rotation.from_euler("z", deg, degrees=True).as_matrix()
           for side, deg in (("Left", 30.0), ("Right", -30.0)) for j in ("Arm", "ForeArm", "Hand")}  # fmt: skip


def limits(name: str) -> tuple[Range, Range, Range]:
    """The (x, y, z) ranges of joint ``name`` in the left-side convention."""
    return LIMITS[name.replace("Right", "Left", 1) if name.startswith("Right") else name]


def _frame(name: str) -> np.ndarray | None:
    return _FRAMES.get(name)


def clip_angles(name: str, angles: np.ndarray) -> np.ndarray:
    """(T, 3) left-convention degrees clipped into the joint's limits."""
    lo = np.array([r[0] for r in limits(name)])
    hi = np.array([r[1] for r in limits(name)])
    return np.clip(angles, lo, hi)


def joint_matrices(name: str, angles: np.ndarray) -> np.ndarray:
    """(T, 3) left-convention (x, y, z) degrees -> (T, 3, 3) local rotations of ``name``."""
    a = np.asarray(angles, np.float64).reshape(-1, 3) * (_MIRROR if name.startswith("Right") else 1.0)
    x, y, z = rx(a[:, 0]), ry(a[:, 1]), rz(a[:, 2])
    R = y @ x @ z if name == "Hips" else x @ z @ y
    B = _frame(name)
    return R if B is None else B @ R @ B.T


def joint_angles(name: str, R: np.ndarray) -> np.ndarray:
    """(T, 3, 3) local rotations of ``name`` -> (T, 3) left-convention (x, y, z) degrees."""
    B = _frame(name)
    R = np.asarray(R, np.float64).reshape(-1, 3, 3)
    R = R if B is None else B.T @ R @ B
    if name == "Hips":
        a = Rotation.from_matrix(R).as_euler("YXZ", degrees=True)[:, [1, 0, 2]]
    else:
        a = Rotation.from_matrix(R).as_euler("XZY", degrees=True)[:, [0, 2, 1]]
    return a * (_MIRROR if name.startswith("Right") else 1.0)


def rx(deg: np.ndarray | float) -> np.ndarray:
    """(T, 3, 3) rotations about X by ``deg`` (T,) degrees."""
    r = np.radians(np.atleast_1d(deg))
    c, s, z, o = np.cos(r), np.sin(r), np.zeros_like(r), np.ones_like(r)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


def ry(deg: np.ndarray | float) -> np.ndarray:
    """(T, 3, 3) rotations about Y by ``deg`` (T,) degrees."""
    r = np.radians(np.atleast_1d(deg))
    c, s, z, o = np.cos(r), np.sin(r), np.zeros_like(r), np.ones_like(r)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def rz(deg: np.ndarray | float) -> np.ndarray:
    """(T, 3, 3) rotations about Z by ``deg`` (T,) degrees."""
    r = np.radians(np.atleast_1d(deg))
    c, s, z, o = np.cos(r), np.sin(r), np.zeros_like(r), np.ones_like(r)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def heading_forward(deg: np.ndarray | float) -> np.ndarray:
    """(..., 3) horizontal unit vector a body turned ``deg`` degrees from +Z faces."""
    r = np.radians(deg)
    return np.stack([np.sin(r), np.zeros_like(r), np.cos(r)], -1)


def heading_left(deg: np.ndarray | float) -> np.ndarray:
    """(..., 3) horizontal unit vector to the left of a body turned ``deg`` degrees."""
    r = np.radians(deg)
    return np.stack([np.cos(r), np.zeros_like(r), -np.sin(r)], -1)


def blend(pose: JointAngles, joint: str, target: np.ndarray, w: np.ndarray, sl: slice) -> None:
    """pose[joint][sl] moves towards ``target`` (T, 3) or (3,) by weight ``w`` (T,)."""
    pose[joint][sl] += w[:, None] * (np.asarray(target) - pose[joint][sl])


def add(pose: JointAngles, joint: str, delta: np.ndarray, w: np.ndarray, sl: slice) -> None:
    """pose[joint][sl] += ``delta`` (T, 3) or (3,) times weight ``w`` (T,)."""
    pose[joint][sl] += w[:, None] * np.asarray(delta)
