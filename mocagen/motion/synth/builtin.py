"""Built-in procedural motions for the demo (``mocagen motions synth``).

Eight clips (walk, run, jump, wave, squat, turn, kick, sit_to_stand; 2-5 s at 30 fps)
on the 25-joint skeleton of ``mocagen.motion.synth.skeleton`` (Mixamo joint names),
written as BVH so the demo goes through the same reader and retargeter as user files.
Joint angles are smooth periodic or eased curves within human ranges; the root path
comes from the stance foot (no foot skating) and the body is put on the ground
(lowest foot point at y = 0 on stance frames).

Angle conventions (rest frames world-aligned, Y up, facing +Z, left = +X): negative X
rotation swings a hanging limb forward (hip / shoulder flexion) and bends the forearm
forward; positive X bends the knee; positive X bends the spine and head forward;
Z raises the left arm (+) / right arm (-) sideways; Y turns.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import numpy as np

from mocagen.motion.bvh_write import write_bvh
from mocagen.motion.kinematics import forward_kinematics
from mocagen.motion.synth.curves import bump, ease
from mocagen.motion.synth.skeleton import END_SITES, FOOT_JOINTS, FPS, NAMES, OFFSETS, PARENTS, REST

JointRotations = dict[str, np.ndarray]  # joint name -> (T, 3, 3) local rotations


def _rot(x: np.ndarray | float = 0.0, y: np.ndarray | float = 0.0, z: np.ndarray | float = 0.0) -> np.ndarray:
    """Ry(y) @ Rx(x) @ Rz(z) from degrees (broadcast over frames) -> (T, 3, 3)."""
    from mocagen.geometry.rotations import axis_angle_to_matrix

    x, y, z = np.broadcast_arrays(*(np.deg2rad(np.atleast_1d(np.asarray(a, np.float64))) for a in (x, y, z)))
    zeros = np.zeros_like(x)
    Ry = axis_angle_to_matrix(np.stack([zeros, y, zeros], -1))
    Rx = axis_angle_to_matrix(np.stack([x, zeros, zeros], -1))
    Rz = axis_angle_to_matrix(np.stack([zeros, zeros, z], -1))
    return Ry @ Rx @ Rz


def _gait(t: np.ndarray, freq: float, hip: float, knee: float, arm: float, elbow: float, lean: float) -> JointRotations:
    ph = 2 * np.pi * freq * t
    pose: JointRotations = {"Spine": _rot(x=lean, y=4 * np.sin(ph)), "Hips": _rot(y=-5 * np.sin(ph))}
    for side, sgn, off in (("Left", 1, 0.0), ("Right", -1, np.pi)):
        p = ph + off
        pose[f"{side}UpLeg"] = _rot(x=-hip * np.sin(p) - 0.3 * hip)
        pose[f"{side}Leg"] = _rot(x=5 + knee * np.clip(np.sin(p + 1.2), 0, None) ** 1.5)
        pose[f"{side}Foot"] = _rot(x=-8 * np.sin(p + 0.5))
        pose[f"{side}Arm"] = _rot(x=arm * np.sin(p), z=-sgn * 8)
        pose[f"{side}ForeArm"] = _rot(x=-elbow - 0.4 * elbow * np.sin(p))
    return pose


def _walk(t: np.ndarray) -> JointRotations:
    return _gait(t, 0.9, 22, 45, 18, 15, 3)


def _run(t: np.ndarray) -> JointRotations:
    return _gait(t, 1.4, 35, 85, 35, 75, 12)


def _crouch(amount: np.ndarray, pose: JointRotations, spine: float = 25) -> JointRotations:
    for side in ("Left", "Right"):
        pose[f"{side}UpLeg"] = _rot(x=-95 * amount)
        pose[f"{side}Leg"] = _rot(x=110 * amount)
        pose[f"{side}Foot"] = _rot(x=-25 * amount)
    pose["Spine"] = _rot(x=spine * amount)
    pose["Spine1"] = _rot(x=0.4 * spine * amount)
    return pose


def _squat(t: np.ndarray) -> JointRotations:
    amount = 0.9 * (np.sin(2 * np.pi * t / 2.0 - np.pi / 2) * 0.5 + 0.5)
    pose = _crouch(amount, {})
    for side, sgn in (("Left", 1), ("Right", -1)):
        pose[f"{side}Arm"] = _rot(x=-80 * amount, z=-sgn * 25 * amount)
    return pose


def _jump(t: np.ndarray) -> JointRotations:
    crouch = 0.55 * bump(t, 0.3, 0.8, 0.8, 1.0) + 0.4 * bump(t, 1.45, 1.6, 1.6, 2.2)
    pose = _crouch(crouch, {})
    swing = bump(t, 0.8, 1.0, 1.2, 1.5)
    for side, sgn in (("Left", 1), ("Right", -1)):
        pose[f"{side}Arm"] = _rot(x=40 * crouch - 150 * swing, z=-sgn * 10)
        pose[f"{side}Foot"] = _rot(x=-25 * crouch + 30 * bump(t, 0.95, 1.05, 1.35, 1.45))
    return pose


def _jump_air(t: np.ndarray) -> np.ndarray:
    """Extra height (m) of the flight phase, 1.0 s to 1.45 s, 0.3 m apex."""
    s = np.clip((t - 1.0) / 0.45, 0, 1)
    return 1.2 * s * (1 - s)


def _wave(t: np.ndarray) -> JointRotations:
    up = bump(t, 0.2, 0.8, 2.4, 2.9)
    wave = up * 25 * np.sin(2 * np.pi * 2.0 * t)
    return {"RightArm": _rot(z=-125 * up, x=-20 * up), "RightForeArm": _rot(z=-30 * up + wave, x=-30 * up),
            "Head": _rot(y=-15 * up), "LeftArm": _rot(z=-5 * up)}  # fmt: skip


def _turn(t: np.ndarray) -> JointRotations:
    ph = 2 * np.pi * 1.2 * t
    step = bump(t, 0.2, 0.5, 2.3, 2.7)
    pose: JointRotations = {"Head": _rot(y=20 * step)}
    for side, off in (("Left", 0.0), ("Right", np.pi)):
        lift = step * np.clip(np.sin(ph + off), 0, None)
        pose[f"{side}UpLeg"] = _rot(x=-30 * lift)
        pose[f"{side}Leg"] = _rot(x=50 * lift)
        pose[f"{side}ForeArm"] = _rot(x=-20 * step)
    return pose


def _kick(t: np.ndarray) -> JointRotations:
    chamber = bump(t, 0.5, 1.0, 1.25, 1.6)
    extend = bump(t, 0.95, 1.15, 1.3, 1.6)
    pose: JointRotations = {"RightUpLeg": _rot(x=-85 * chamber), "RightLeg": _rot(x=100 * chamber * (1 - extend)),
                  "RightFoot": _rot(x=20 * extend), "LeftLeg": _rot(x=12 * chamber),
                  "Spine": _rot(x=-12 * chamber), "LeftArm": _rot(x=-40 * chamber, z=20 * chamber),
                  "RightArm": _rot(x=30 * chamber, z=-20 * chamber)}  # fmt: skip
    return pose


def _sit_to_stand(t: np.ndarray) -> JointRotations:
    sit = 1 - ease(t, 1.2, 3.0)
    lean = bump(t, 0.4, 1.4, 1.8, 3.2)
    pose = _crouch(0.82 * sit, {}, spine=0)
    pose["Spine"] = _rot(x=45 * lean + 5 * sit)
    pose["Neck"] = _rot(x=-15 * lean)
    for side in ("Left", "Right"):
        pose[f"{side}Arm"] = _rot(x=-35 * lean - 20 * sit)
        pose[f"{side}ForeArm"] = _rot(x=-30 * sit)
    return pose


class BuiltinClip(NamedTuple):
    """One built-in clip: its length, joint rotations over time, and how its root moves."""

    duration_s: float
    pose: Callable[[np.ndarray], JointRotations]  # times (T,) s -> joint rotations
    walks: bool  # the root moves forward with the stance feet
    yaw_deg: Callable[[np.ndarray], np.ndarray] | None  # turn of the whole body over time
    flight_m: Callable[[np.ndarray], np.ndarray] | None  # extra root height over time (jumps)


CLIPS: dict[str, BuiltinClip] = {
    "walk": BuiltinClip(4.0, _walk, True, None, None),
    "run": BuiltinClip(3.0, _run, True, None, None),
    "jump": BuiltinClip(3.0, _jump, False, None, _jump_air),
    "wave": BuiltinClip(3.0, _wave, False, None, None),
    "squat": BuiltinClip(4.0, _squat, False, None, None),
    "turn": BuiltinClip(3.0, _turn, False, lambda t: 180 * ease(t, 0.3, 2.6), None),
    "kick": BuiltinClip(2.5, _kick, False, None, None),
    "sit_to_stand": BuiltinClip(4.0, _sit_to_stand, False, None, None),
}


def _place(rot: np.ndarray, progress: bool, air: np.ndarray | None) -> np.ndarray:
    """Root translation (T, 3): feet on the ground, and stance-foot progression."""
    T = rot.shape[0]
    _, pos = forward_kinematics(PARENTS, rot, np.zeros((T, 3)), OFFSETS)
    heights = pos[:, FOOT_JOINTS, 1] - REST[FOOT_JOINTS, 1]
    root = np.zeros((T, 3))
    root[:, 1] = REST[0, 1] - heights.min(axis=1) + (0 if air is None else air)
    if progress:  # move the root so the lowest foot stays put (a stance foot does not slide)
        for k in range(1, T):
            f = int(np.argmin(heights[k - 1]))
            root[k, [0, 2]] = root[k - 1, [0, 2]] - (pos[k, FOOT_JOINTS[f], [0, 2]] - pos[k - 1, FOOT_JOINTS[f], [0, 2]])
    return root


def synth_clip(name: str) -> tuple[np.ndarray, np.ndarray]:
    """Local rotations (T, 25, 3, 3) and root translation (T, 3) metres of clip ``name``."""
    duration, fn, progress, yaw, air = CLIPS[name]
    t = np.arange(int(round(duration * FPS)) + 1) / FPS
    rot = np.broadcast_to(np.eye(3), (len(t), len(NAMES), 3, 3)).copy()
    for joint, R in fn(t).items():
        rot[:, NAMES.index(joint)] = np.broadcast_to(R, (len(t), 3, 3))
    if yaw is not None:
        rot[:, 0] = _rot(y=yaw(t)) @ rot[:, 0]
    return rot, _place(rot, progress, None if air is None else air(t))


def write_synth_clips(out_dir: str | os.PathLike[str]) -> list[Path]:
    """Write every clip of CLIPS as ``<out_dir>/<name>.bvh``; returns the paths."""
    out = []
    for name in CLIPS:
        rot, root = synth_clip(name)
        out.append(write_bvh(Path(out_dir) / f"{name}.bvh", NAMES, PARENTS, OFFSETS, rot, root, FPS, END_SITES))
    return out
