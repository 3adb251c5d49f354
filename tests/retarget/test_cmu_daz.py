"""The built-in cmu_daz map (the CMU library's Daz/Poser-style FBX conversion): the shared
CMU 01_01 BVH re-expressed on that rig (Daz names, a clip-named root node, l/rButtock
links, static two-bone fingers, no toe joint) retargets like the original."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mocagen.body.skeleton import JOINT_INDEX
from mocagen.motion import load_motion
from mocagen.motion.clip import SourceClip
from mocagen.motion.kinematics import forward_kinematics
from mocagen.retarget.check import check_transfer
from mocagen.retarget.maps import detect_map
from mocagen.retarget.transfer import transfer

CMU_BVH = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "motion" / "bvh" / "cmu_mb" / "01_01.bvh"
pytestmark = pytest.mark.skipif(not CMU_BVH.is_file(), reason=f"shared CMU file absent: {CMU_BVH}")

# Daz name -> cgspeed name (None: a new static joint, placed relative to its parent).
DAZ = {"01_01": None, "hip": "Hips", "abdomen": "LowerBack", "chest": "Spine1", "neck": "Neck1", "head": "Head"}
for _s, _side in (("l", "Left"), ("r", "Right")):
    DAZ |= {f"{_s}Collar": f"{_side}Shoulder", f"{_s}Shldr": f"{_side}Arm", f"{_s}ForeArm": f"{_side}ForeArm",
            f"{_s}Hand": f"{_side}Hand", f"{_s}Thumb1": None, f"{_s}Thumb2": None, f"{_s}Mid1": None,
            f"{_s}Mid2": None, f"{_s}Buttock": f"{_s.upper()}HipJoint", f"{_s}Thigh": f"{_side}UpLeg",
            f"{_s}Shin": f"{_side}Leg", f"{_s}Foot": f"{_side}Foot"}  # fmt: skip
PARENT = {"hip": "01_01", "abdomen": "hip", "chest": "abdomen", "neck": "chest", "head": "neck"}
for _s in "lr":
    PARENT |= {f"{_s}Collar": "chest", f"{_s}Shldr": f"{_s}Collar", f"{_s}ForeArm": f"{_s}Shldr",
               f"{_s}Hand": f"{_s}ForeArm", f"{_s}Thumb1": f"{_s}Hand", f"{_s}Thumb2": f"{_s}Thumb1",
               f"{_s}Mid1": f"{_s}Hand", f"{_s}Mid2": f"{_s}Mid1", f"{_s}Buttock": "hip",
               f"{_s}Thigh": f"{_s}Buttock", f"{_s}Shin": f"{_s}Thigh", f"{_s}Foot": f"{_s}Shin"}  # fmt: skip
STATIC = {"Thumb1": (0.02, 0.0, 0.03), "Thumb2": (0.04, 0, 0), "Mid1": (0.09, 0, 0), "Mid2": (0.03, 0, 0)}


def daz_clip(src: SourceClip) -> SourceClip:
    """``src`` on the Daz rig: world rotations and positions kept for every joint it has."""
    W, P = forward_kinematics(src.parents, src.rotations, src.root_translation, src.offsets, src.local_translations)
    names = list(DAZ)
    T = src.num_frames
    Wd, Pd = np.zeros((T, len(names), 3, 3)), np.zeros((T, len(names), 3))
    Wd[:, 0], Pd[:, 0] = np.eye(3), 0.0  # the clip-named root node: identity at the origin
    for k, name in enumerate(names[1:], start=1):
        p = names.index(PARENT[name])
        if DAZ[name] is not None:
            i = src.joint_names.index(DAZ[name])
            Wd[:, k], Pd[:, k] = W[:, i], P[:, i]
        else:  # a finger bone, not animated: fixed in its parent's frame
            side = -1.0 if name.startswith("r") else 1.0
            off = np.array(STATIC[name[1:]]) * np.array([side, 1, 1])
            Wd[:, k], Pd[:, k] = Wd[:, p], Pd[:, p] + np.einsum("tab,b->ta", Wd[:, p], off)
    parents = np.array([-1] + [names.index(PARENT[n]) for n in names[1:]])
    rot = Wd.copy()
    rot[:, 1:] = np.swapaxes(Wd[:, parents[1:]], -1, -2) @ Wd[:, 1:]
    local_t = np.einsum("tjba,tjb->tja", Wd[:, np.maximum(parents, 0)], Pd - Pd[:, np.maximum(parents, 0)])
    local_t[:, 0] = Pd[:, 0]
    return SourceClip(path="01_01_daz", sha256="1" * 64, joint_names=names, parents=parents, offsets=local_t[0].copy(),
                      rest_rotations=np.broadcast_to(np.eye(3), (len(names), 3, 3)).copy(), rotations=rot,
                      root_translation=Pd[:, 0].copy(), fps=src.fps, local_translations=local_t)  # fmt: skip


def test_daz_rig_retargets_like_the_cmu_bvh(body) -> None:  # type: ignore[no-untyped-def]
    src = load_motion(CMU_BVH)
    src = SourceClip(**{**src.__dict__, "rotations": src.rotations[:720], "root_translation": src.root_translation[:720],
                        "local_translations": None})  # 6 s at 120 fps  # fmt: skip
    daz = daz_clip(src)
    assert detect_map(daz.joint_names).name == "cmu_daz"
    ref, got = transfer(src, body), transfer(daz, body)
    row = check_transfer(got)
    assert row.ok and row.angle_p95_deg < 0.01 and row.bones == 18, row  # 24 with index, ring and pinky fingers
    covered = {n for n, j in JOINT_INDEX.items() if got.clip.coverage[j]}
    assert {"left_thumb2", "right_hand", "right_middle2", "left_hip", "left_ankle"} <= covered
    assert "left_foot" not in covered  # no toe joint in the rig
    # the limbs and collars move as in the original (same source bones). This rig's neck joint is
    # cgspeed's upper neck (Neck1), where cmu_mb takes the neck's base (Neck): the neck, and the
    # spine through the pelvis' up reference (pelvis -> neck), follow where a rig puts its neck.
    body_joints = [JOINT_INDEX[n] for n in ("left_hip", "right_knee", "left_collar", "left_shoulder", "right_elbow")]
    diff = np.abs(ref.clip.theta[:, body_joints] - got.clip.theta[:, body_joints]).max()
    assert diff < 0.05, diff  # radians
    # without a toe joint the foot is calibrated: the ball of the foot touches the floor and never sinks
    posed = _posed(got)
    for side in ("left", "right"):
        ball = JOINT_INDEX[f"{side}_foot"]
        height = posed[:, ball, 1] - got.rest_joints[ball, 1]
        assert -0.01 < height.min() < 0.01, (side, height.min())


def _posed(tr):  # type: ignore[no-untyped-def]
    from mocagen.retarget.check import _posed_joints

    return _posed_joints(tr)
