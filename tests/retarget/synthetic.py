"""A synthetic source skeleton = the template's own joints under MakeHuman names, with
a known motion, and the same motion re-expressed in arbitrary joint frames (so its
zero-rotation pose is anything: T-pose, Bandai-like, random)."""

from __future__ import annotations

import numpy as np

from mocagen.body.skeleton import JOINT_INDEX, JOINT_NAMES, PARENTS
from mocagen.geometry.rotations import axis_angle_to_matrix
from mocagen.motion.clip import SourceClip
from mocagen.motion.kinematics import forward_kinematics
from mocagen.retarget.maps import BUILTIN_MAPS

_HINGES = ("left_knee", "right_knee", "left_elbow", "right_elbow")


def source_names() -> list[str]:
    inverse = {v: k for k, v in BUILTIN_MAPS["makehuman"].joints.items()}
    table = {k: v for v, k in inverse.items()}
    return [table.get(n, n + "_extra") for n in JOINT_NAMES[1:]]


def hinge_axis(rest: np.ndarray, name: str) -> np.ndarray:
    """The axis a template knee (+X) or elbow (normal of its rest bend plane) flexes about."""
    if "knee" in name:
        return np.array([1.0, 0.0, 0.0])
    side = name.split("_")[0]
    s, e, w = (rest[JOINT_INDEX[f"{side}_{n}"]] for n in ("shoulder", "elbow", "wrist"))
    n = np.cross(e - s, w - e)
    return n / np.linalg.norm(n)


def known_motion(rng: np.random.Generator, rest: np.ndarray, frames: int = 90) -> np.ndarray:
    """(T, 57, 3, 3) smooth local rotations of template joints 1..57; knees and elbows
    bend about their hinge axes only, the rest turn about zero-mean sinusoids."""
    t = np.arange(frames)[:, None] / 30.0
    freq = rng.uniform(0.3, 1.2, (1, 57, 3))
    phase = rng.uniform(0, 2 * np.pi, (1, 57, 3))
    amp = rng.uniform(0.05, 0.35, (1, 57, 3))
    aa = amp * np.sin(2 * np.pi * freq * t[..., None] + phase)
    for name in _HINGES:
        j = JOINT_INDEX[name] - 1
        bend = 0.6 + 0.5 * np.sin(2 * np.pi * 0.7 * t[:, 0] + phase[0, j, 0])
        aa[:, j] = bend[:, None] * hinge_axis(rest, name)
    aa[:, 0, 1] += np.linspace(0, 1.5, frames)  # pelvis turns
    return axis_angle_to_matrix(aa)


def make_source(rest: np.ndarray, local: np.ndarray, frames_rot: np.ndarray | None = None) -> SourceClip:
    """A SourceClip of joints 1..57 of the template. frames_rot (57, 3, 3): joint j's local
    frame is the world-aligned one times frames_rot[j] (None: identity)."""
    J = 57
    parents = PARENTS[1:] - 1
    parents[0] = -1
    A = np.broadcast_to(np.eye(3), (J, 3, 3)) if frames_rot is None else frames_rot
    offsets = rest[1:].copy()
    offsets[1:] -= rest[1:][parents[1:]]
    Ap = A[np.maximum(parents, 0)]
    offsets[1:] = np.einsum("jba,jb->ja", Ap[1:], offsets[1:])  # A_p^T o
    rot = local.copy()
    rot[:, 1:] = np.swapaxes(Ap[1:], -1, -2) @ local[:, 1:] @ A[1:]
    rot[:, 0] = local[:, 0] @ A[0]
    T = local.shape[0]
    root = np.tile(rest[1], (T, 1)) + np.linspace([0, 0, 0], [0.5, 0, 1.0], T)
    return SourceClip(path="<synthetic>", sha256="0" * 64, joint_names=source_names(), parents=parents,
                      offsets=offsets, rest_rotations=np.broadcast_to(np.eye(3), (J, 3, 3)).copy(),
                      rotations=rot, root_translation=root, fps=30.0)  # fmt: skip


def world_rotations(clip: SourceClip) -> np.ndarray:
    W, _ = forward_kinematics(clip.parents, clip.rotations, clip.root_translation, clip.offsets)
    return W
