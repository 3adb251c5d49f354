"""The transfer does not depend on the source's rest pose or joint frames, and recovers
a known motion (including twist) when the source skeleton is the template's own."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from synthetic import known_motion, make_source, world_rotations

from mocagen.body.lbs import forward_kinematics
from mocagen.body.skeleton import JOINT_INDEX
from mocagen.geometry.rotations import axis_angle_to_matrix
from mocagen.retarget.solve import yaw_matrix
from mocagen.retarget.transfer import transfer

_FEET = ("left_ankle", "right_ankle", "left_foot", "right_foot")


def _world(tr, body) -> np.ndarray:  # type: ignore[no-untyped-def]
    R = axis_angle_to_matrix(tr.clip.theta.astype(np.float64))
    return forward_kinematics(R, body.rest_joints(None), body.parents, tr.clip.root_translation.astype(np.float64))


def _angle_deg(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    rel = np.swapaxes(A, -1, -2) @ B
    return np.degrees(np.linalg.norm(Rotation.from_matrix(rel.reshape(-1, 3, 3)).as_rotvec(), axis=-1)).reshape(A.shape[:-2])


@pytest.fixture(scope="module")
def motion(body):  # type: ignore[no-untyped-def]
    rest = body.rest_joints(None)
    return rest, known_motion(np.random.default_rng(7), rest)


@pytest.mark.parametrize("frames_seed", [1, 2, "tpose"])
def test_same_result_whatever_the_rest_pose(body, motion, frames_seed) -> None:  # type: ignore[no-untyped-def]
    rest, local = motion
    if frames_seed == "tpose":  # arms horizontal at zero rotation (Mixamo / CMU MotionBuilder style)
        A = np.broadcast_to(np.eye(3), (57, 3, 3)).copy()
        for side, sign in (("left", 1), ("right", -1)):
            for name in ("shoulder", "elbow", "wrist", "hand"):
                A[JOINT_INDEX[f"{side}_{name}"] - 1] = Rotation.from_rotvec([0, 0, -sign * np.pi / 4]).as_matrix()
    else:  # random joint frames: the zero pose is scrambled like Bandai's (bones along odd axes)
        A = Rotation.random(57, random_state=frames_seed).as_matrix()
    ref = _world(transfer(make_source(rest, local), body), body)
    other = _world(transfer(make_source(rest, local, A), body), body)
    assert _angle_deg(ref[..., :3, :3], other[..., :3, :3]).max() < 1e-3
    assert np.abs(ref[..., :3, 3] - other[..., :3, 3]).max() < 1e-6


def test_known_motion_recovered_with_twist(body, motion) -> None:  # type: ignore[no-untyped-def]
    rest, local = motion
    src = make_source(rest, local, Rotation.random(57, random_state=3).as_matrix())
    truth = world_rotations(make_source(rest, local))  # template joints 1..57, world-aligned frames
    tr = transfer(src, body)
    H = yaw_matrix(np.array(-np.radians(tr.clip.meta["source_heading_deg"])))
    err = _angle_deg(_world(tr, body)[:, 1:, :3, :3], H @ truth)
    keep = tr.clip.coverage[1:].copy()
    keep[[JOINT_INDEX[n] - 1 for n in _FEET]] = False  # feet are re-pitched to the flat-foot calibration
    err = err[:, keep]
    assert np.median(err) < 2.0
    assert np.percentile(err, 95) < 6.0
    assert err.max() < 10.0
