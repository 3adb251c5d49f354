"""Labels that describe the motion, not the rig: the same capture on two skeletons gives the
same collar and shoulder rotations.

Shared data: a CMU BVH with its collar joints moved (every other joint keeps its world
position and rotation), as rigs place them differently. With ../motion-corpora present: the
same CMU captures in cgspeed's 3dsMax BVH conversion (../shared) and in the CMU library's
Daz FBX conversion (docs/building.md, "MOCA from real motion").
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mocagen.body.skeleton import JOINT_NAMES, SMPL24_INDEX
from mocagen.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle
from mocagen.motion import load_motion
from mocagen.motion.clip import SourceClip
from mocagen.motion.kinematics import forward_kinematics
from mocagen.retarget.transfer import transfer

ROOT = Path(__file__).resolve().parents[2]
CMU_MAX = ROOT / ".." / "shared" / "data" / "motion" / "bvh" / "cmu_max"
DAZ = ROOT / ".." / "motion-corpora" / "cmu" / "131"
BODY23 = SMPL24_INDEX[1:]


def _angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Geodesic angle (deg) between axis-angle rotations a, b (..., 3): that of R_a^T R_b."""
    ra, rb = axis_angle_to_matrix(a.astype(np.float64)), axis_angle_to_matrix(b.astype(np.float64))
    return np.degrees(np.linalg.norm(matrix_to_axis_angle(np.swapaxes(ra, -1, -2) @ rb), axis=-1))


def _moved_collars(src: SourceClip, shift: np.ndarray) -> SourceClip:
    """``src`` with both collar joints moved by ``shift`` (m, in their parent's frame, x mirrored
    for the right side); the shoulders get per-frame local translations that keep them where they were."""
    W, _ = forward_kinematics(src.parents, src.rotations, src.root_translation, src.offsets, src.local_translations)
    T, J = src.rotations.shape[:2]
    local_t = np.broadcast_to(src.offsets, (T, J, 3)).copy()
    local_t[:, 0] = src.root_translation
    for side in ("Left", "Right"):
        c, s = src.joint_names.index(f"{side}Collar"), src.joint_names.index(f"{side}Shoulder")
        d = shift * np.array([1.0 if side == "Left" else -1.0, 1.0, 1.0])
        local_t[:, c] += d
        parent = W[:, src.parents[c]]
        local_t[:, s] -= np.einsum("tba,tbc,c->ta", W[:, c], parent, d)  # W_c^T W_parent d
    return SourceClip(**{**src.__dict__, "local_translations": local_t, "path": src.path + " (moved collars)"})


@pytest.mark.skipif(not CMU_MAX.is_dir(), reason=f"shared CMU BVH absent: {CMU_MAX}")
def test_moving_the_collar_joints_leaves_the_labels(body) -> None:  # type: ignore[no-untyped-def]
    src = load_motion(CMU_MAX / "131_01.bvh")
    shift = np.array([0.0, -0.03, 0.02])  # 3.6 cm down and forward, across the collar bone
    moved = _moved_collars(src, shift)
    Wa, Pa = forward_kinematics(src.parents, src.rotations, src.root_translation, src.offsets, src.local_translations)
    Wb, Pb = forward_kinematics(moved.parents, moved.rotations, moved.root_translation, moved.offsets,
                                moved.local_translations)  # fmt: skip
    collars = [src.joint_names.index(f"{s}Collar") for s in ("Left", "Right")]
    others = [j for j in range(len(src.joint_names)) if j not in collars]
    assert np.abs(Pa[:, others] - Pb[:, others]).max() < 1e-9 and np.abs(Wa - Wb).max() == 0.0
    assert np.linalg.norm(Pa[:, collars] - Pb[:, collars], axis=-1).min() > 0.03  # the collars did move
    a, b = transfer(src, body).clip.theta, transfer(moved, body).clip.theta
    diff = _angles(a[:, BODY23], b[:, BODY23])  # (T, 23) deg
    per_joint = dict(zip([JOINT_NAMES[j] for j in BODY23], diff.max(0), strict=True))
    # a collar bone matched to the rig's collar -> shoulder line turns with the shift, and the
    # shoulder's local rotation with it: up to 10.0 deg here
    assert max(per_joint.values()) < 0.01, per_joint


@pytest.mark.skipif(not (CMU_MAX.is_dir() and DAZ.is_dir()), reason=f"CMU library (Daz FBX) absent: {DAZ}")
@pytest.mark.parametrize(("trial", "body23_max", "arms_max"), [("131_01", 13.0, 8.0), ("131_03", 12.0, 8.0)])
def test_same_cmu_capture_in_two_conversions(body, trial: str, body23_max: float, arms_max: float) -> None:  # type: ignore[no-untyped-def]
    a = transfer(load_motion(CMU_MAX / f"{trial}.bvh"), body).clip.theta
    b = transfer(load_motion(DAZ / f"{trial}.fbx"), body).clip.theta
    n = min(len(a), len(b))  # both conversions resample to the same 30 fps frames (off by one at the end)
    diff = _angles(a[:n][:, BODY23], b[:n][:, BODY23]).mean(0)
    per_joint = dict(zip([JOINT_NAMES[j] for j in BODY23], diff.round(1), strict=True))
    # measured: body-23 11.7 / 10.6 deg (collars and shoulders 3.6-6.0, neck 12.7-13.0); the rest is
    # the two conversions' own elbows (17 deg) and hands (32-49 deg), not the transfer
    assert diff.mean() < body23_max, per_joint
    arms = [per_joint[f"{s}_{j}"] for s in ("left", "right") for j in ("collar", "shoulder")]
    assert max(arms) < arms_max, per_joint
    assert per_joint["neck"] < 16.0, per_joint
