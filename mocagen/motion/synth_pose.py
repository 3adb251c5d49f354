"""Joint angle conventions, human joint limits and the leg IK of the generated motion
sets (``mocagen.motion.synth_gen``), on the 25-joint skeleton of ``mocagen.motion.synth``.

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
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from mocagen.motion.synth import NAMES, OFFSETS

Range = tuple[float, float]
# joint -> ((x lo, hi), (y lo, hi), (z lo, hi)) degrees, left side (README "Generated motion sets").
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
J = {n: i for i, n in enumerate(NAMES)}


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
    x, y, z = _rx(a[:, 0]), _ry(a[:, 1]), _rz(a[:, 2])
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


def _rz(deg: np.ndarray | float) -> np.ndarray:
    r = np.radians(np.atleast_1d(deg))
    c, s, z, o = np.cos(r), np.sin(r), np.zeros_like(r), np.ones_like(r)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


# --- legs -------------------------------------------------------------------------
KNEE_MIN_DEG = 4.0  # knees never lock straight: the longest reach is at 4 deg
_KNEE = np.linspace(KNEE_MIN_DEG, 150.0, 1461)


def _rx(deg: np.ndarray | float) -> np.ndarray:
    r = np.radians(np.atleast_1d(deg))
    c, s, z, o = np.cos(r), np.sin(r), np.zeros_like(r), np.ones_like(r)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


def _ry(deg: np.ndarray | float) -> np.ndarray:
    r = np.radians(np.atleast_1d(deg))
    c, s, z, o = np.cos(r), np.sin(r), np.zeros_like(r), np.ones_like(r)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _basis(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(T, 3, 3) orthonormal columns [a, b orthogonalized, a x b]."""
    a = _unit(a)
    b = _unit(b - np.sum(a * b, -1, keepdims=True) * a)
    return np.stack([a, b, np.cross(a, b)], -1)


def reach_m(side: str) -> float:
    """Longest hip-to-ankle distance of the ``side`` leg (knee at KNEE_MIN_DEG)."""
    thigh, shank = OFFSETS[J[f"{side}Leg"]], OFFSETS[J[f"{side}Foot"]]
    return float(np.linalg.norm(thigh + _rx(np.array(KNEE_MIN_DEG))[0] @ shank))


_LENGTHS = {side: np.linalg.norm(OFFSETS[J[f"{side}Leg"]] + np.einsum("kab,b->ka", _rx(_KNEE), OFFSETS[J[f"{side}Foot"]]), axis=-1)
            for side in ("Left", "Right")}  # fmt: skip


def solve_leg(side: str, R0: np.ndarray, p0: np.ndarray, ankle: np.ndarray, foot_yaw: np.ndarray,
              foot_pitch: np.ndarray, toe: np.ndarray) -> dict[str, np.ndarray]:  # fmt: skip
    """Two-bone IK of one leg: local hip, knee, ankle and toe rotations (T, 3, 3) that put
    the ankle at ``ankle`` (T, 3) with the foot turned ``foot_yaw`` and pitched
    ``foot_pitch`` (T,) degrees (+ = toes down) and the toes bent ``toe`` (T,) degrees;
    the knee points along the foot (up when the leg points forward). Hip and ankle are
    clipped into LIMITS (the foot then lands slightly off its target)."""
    hip_off, thigh, shank = (OFFSETS[J[f"{side}{n}"]] for n in ("UpLeg", "Leg", "Foot"))
    hip = p0 + np.einsum("tab,b->ta", R0, hip_off)
    v = ankle - hip
    # 1. Knee flexion from the hip-ankle distance (|thigh + Rx(k) shank| falls with k).
    lengths = _LENGTHS[side]
    knee = np.interp(np.linalg.norm(v, axis=-1), lengths[::-1], _KNEE[::-1])
    Rk = _rx(knee)
    u = thigh + np.einsum("tab,b->ta", Rk, shank)
    # 2. Aim the leg, knee towards the foot's forward (and up as the leg points forward).
    fwd = np.stack([np.sin(np.radians(foot_yaw)), np.zeros_like(foot_yaw), np.cos(np.radians(foot_yaw))], -1)
    pole = fwd + 2.0 * np.clip(np.sum(_unit(v) * fwd, -1), 0, None)[:, None] * np.array([0.0, 1.0, 0.0])
    W = _basis(v, pole) @ np.swapaxes(_basis(u, np.broadcast_to([0.0, 0.0, 1.0], u.shape)), -1, -2)
    name = f"{side}UpLeg"
    R_hip = joint_matrices(name, clip_angles(name, joint_angles(name, np.swapaxes(R0, -1, -2) @ W)))
    # 3. Foot: world yaw/pitch, expressed below the (possibly clipped) shank.
    shank_w = R0 @ R_hip @ Rk
    F = _ry(foot_yaw) @ _rx(foot_pitch)
    name = f"{side}Foot"
    R_foot = joint_matrices(name, clip_angles(name, joint_angles(name, np.swapaxes(shank_w, -1, -2) @ F)))
    name = f"{side}ToeBase"
    R_toe = joint_matrices(name, clip_angles(name, np.stack([toe, 0 * toe, 0 * toe], -1)))
    return {f"{side}UpLeg": R_hip, f"{side}Leg": Rk, f"{side}Foot": R_foot, f"{side}ToeBase": R_toe}
