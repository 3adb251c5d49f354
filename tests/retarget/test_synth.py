"""The built-in procedural clips read back through the BVH reader and look like people."""

from __future__ import annotations

import numpy as np
import pytest

from mocagen.body.lbs import forward_kinematics
from mocagen.body.skeleton import JOINT_INDEX
from mocagen.geometry.rotations import axis_angle_to_matrix
from mocagen.motion import load_motion
from mocagen.motion.synth import CLIPS, write_synth_clips
from mocagen.retarget.check import check_transfer
from mocagen.retarget.transfer import transfer


@pytest.fixture(scope="module")
def clips(tmp_path_factory: pytest.TempPathFactory, body) -> dict:  # type: ignore[no-untyped-def,type-arg]
    out = {}
    for path in write_synth_clips(tmp_path_factory.mktemp("synth")):
        tr = transfer(load_motion(path), body)
        R = axis_angle_to_matrix(tr.clip.theta.astype(np.float64))
        world = forward_kinematics(R, body.rest_joints(None), body.parents, tr.clip.root_translation.astype(np.float64))
        out[path.stem] = (tr, world[..., :3, 3])
    return out


def test_eight_named_clips_of_two_to_five_seconds(clips) -> None:  # type: ignore[no-untyped-def]
    assert set(clips) == {"walk", "run", "jump", "wave", "squat", "turn", "kick", "sit_to_stand"} == set(CLIPS)
    for tr, _ in clips.values():
        assert tr.clip.joint_map == "mixamo"
        assert 2.0 <= (tr.clip.num_frames - 1) / 30.0 <= 5.0


def test_retarget_check_passes(clips) -> None:  # type: ignore[no-untyped-def]
    for name, (tr, _) in clips.items():
        row = check_transfer(tr)
        assert row.ok and row.angle_p95_deg < 1.0 and row.ground_min_cm > -0.5, (name, row)


def _knee_flexion_deg(pos: np.ndarray, side: str) -> np.ndarray:
    h, k, a = (pos[:, JOINT_INDEX[f"{side}_{n}"]] for n in ("hip", "knee", "ankle"))
    u, v = k - h, a - k
    cos = np.sum(u * v, -1) / (np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1))
    return np.degrees(np.arccos(np.clip(cos, -1, 1)))


def test_human_ranges_and_what_each_clip_does(clips) -> None:  # type: ignore[no-untyped-def]
    for name, (_, pos) in clips.items():
        for side in ("left", "right"):
            assert _knee_flexion_deg(pos, side).max() < 150, name
        head_above_pelvis = pos[:, JOINT_INDEX["head"], 1] - pos[:, JOINT_INDEX["pelvis"], 1]
        assert head_above_pelvis.min() > 0.2, name  # nobody folds in half or flips over
    pelvis = {n: p[:, JOINT_INDEX["pelvis"]] for n, (_, p) in clips.items()}
    assert pelvis["walk"][-1, 2] - pelvis["walk"][0, 2] > 3.0  # ~1 m/s for 4 s
    assert pelvis["run"][-1, 2] - pelvis["run"][0, 2] > pelvis["walk"][-1, 2] - pelvis["walk"][0, 2]
    feet = [JOINT_INDEX[n] for n in ("left_ankle", "right_ankle")]
    jump_pos = clips["jump"][1]
    assert jump_pos[:, feet, 1].min(axis=1).max() > 0.2  # both feet leave the ground
    assert pelvis["squat"][:, 1].min() < pelvis["squat"][0, 1] - 0.25
    assert pelvis["sit_to_stand"][0, 1] < pelvis["sit_to_stand"][-1, 1] - 0.25
    wrist = clips["wave"][1][:, JOINT_INDEX["right_wrist"], 1]
    assert wrist.max() > clips["wave"][1][:, JOINT_INDEX["head"], 1].max()  # hand above the head
    kick_ankle = clips["kick"][1][:, JOINT_INDEX["right_ankle"], 1]
    assert kick_ankle.max() > 0.5
    tr_turn = clips["turn"][0]
    yaw = np.degrees(np.linalg.norm(tr_turn.clip.theta[-1, 0]))
    assert 150 < yaw < 210
