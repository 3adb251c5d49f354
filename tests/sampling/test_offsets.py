"""sampling.pose_offsets: constant joint offsets of train-split bodies (mocagen.sampling.offsets)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from mocagen.body.lbs import ShapedBody
from mocagen.motion.clip import RetargetedClip
from mocagen.sampling.offsets import OFFSET_JOINTS, apply_pose_offsets, draw_offsets, offset_theta


def _bent_arms(template, n: int = 4) -> np.ndarray:
    rng = np.random.default_rng(0)
    theta = (rng.normal(0.0, 0.15, (n, len(template.parents), 3))).astype(np.float32)
    names = list(template.joint_names)
    for side, s in (("left", 1.0), ("right", -1.0)):
        theta[:, names.index(f"{side}_elbow")] = [0.0, -1.2 * s, 0.0]  # elbows bent 69 deg
    return theta


def test_offsets_are_seeded_bounded_and_only_at_their_joints(template) -> None:
    names = list(template.joint_names)
    a = draw_offsets(template, 1.0, 7, "seq", "id")
    assert {names[j] for j in a} == set(OFFSET_JOINTS)
    b = draw_offsets(template, 1.0, 7, "seq", "id")
    c = draw_offsets(template, 1.0, 7, "seq", "id2")
    assert all(np.array_equal(a[j], b[j]) for j in a) and any(not np.allclose(a[j], c[j]) for j in a)
    for j, rv in a.items():
        swing, twist = OFFSET_JOINTS[names[j]]
        assert np.degrees(np.linalg.norm(rv)) <= np.hypot(np.hypot(swing, swing), twist) + 1e-6
    theta = _bent_arms(template)
    out = offset_theta(theta, a)
    changed = {names[j] for j in range(len(names)) if not np.allclose(out[:, j], theta[:, j], atol=1e-6)}
    assert changed <= set(OFFSET_JOINTS) and len(changed) >= 8
    # the offset is a constant rotation in the joint's frame: R^T R' is the offset on every frame
    for j, rv in a.items():
        rel = Rotation.from_rotvec(theta[:, j].astype(np.float64)).inv() * Rotation.from_rotvec(out[:, j].astype(np.float64))
        np.testing.assert_allclose(rel.as_rotvec(), np.broadcast_to(rv, (len(theta), 3)), atol=1e-5)
    m = RetargetedClip(theta, np.zeros((len(theta), 3), np.float32), 30.0, np.ones(len(names), bool), "", "", 30.0, "")
    assert apply_pose_offsets(m, template, 0.0, 7, "seq", "id") is m
    moved = apply_pose_offsets(m, template, 1.0, 7, "seq", "id")
    np.testing.assert_array_equal(moved.theta, out)
    assert moved.root_translation is m.root_translation and moved.fps == m.fps and moved.num_frames == len(theta)


def test_a_twist_keeps_the_bone_and_turns_what_hangs_from_it(template) -> None:
    """A shoulder twist leaves the elbow where it was and swings the bent forearm about the
    upper arm; a wrist offset leaves the wrist and moves the hand."""
    names = list(template.joint_names)
    J = {n: names.index(n) for n in ("left_shoulder", "left_elbow", "left_wrist", "left_hand", "left_knee")}
    theta = _bent_arms(template)
    rest = np.asarray(template.rest_joints(None))
    body = ShapedBody(template)
    base = body.world(theta)[..., :3, 3]
    for joint, kept, moved in (("left_shoulder", "left_elbow", "left_wrist"), ("left_wrist", "left_wrist", "left_hand")):
        child = {"left_shoulder": "left_elbow", "left_wrist": "left_hand"}[joint]
        axis = rest[J[child]] - rest[J[joint]]
        rv = np.radians(25.0) * axis / np.linalg.norm(axis) if joint == "left_shoulder" else np.radians([25.0, 0.0, 0.0])
        moved_pos = body.world(offset_theta(theta, {J[joint]: rv}))[..., :3, 3]
        assert np.abs(moved_pos[:, J[kept]] - base[:, J[kept]]).max() < 1e-6
        shift = np.linalg.norm(moved_pos[:, J[moved]] - base[:, J[moved]], axis=-1)
        assert (shift > 0.02).all(), shift  # metres: the forearm / hand turns
        assert np.abs(moved_pos[:, J["left_knee"]] - base[:, J["left_knee"]]).max() < 1e-9
