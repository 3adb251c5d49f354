"""Ground-truth consistency checks pass on rendered frames and fail on corrupted ones."""

from __future__ import annotations

import numpy as np
import pytest

from mocagen.geometry.projection import frame_camera, make_camera
from mocagen.render.groundtruth import (
    check_frame,
    check_joints_on_parts,
    check_surface_reprojection,
    check_visibility,
    joint_depth_tolerance,
    joint_part_sets,
    joint_visibility,
)

pytestmark = pytest.mark.gl


@pytest.fixture(scope="module")
def frames(gl_context, fake_body):
    """Rendered frames of the fake body from four non-side views."""
    from mocagen.render.iuv import IUVRenderer

    b = fake_body
    tol = joint_depth_tolerance(b.vertices, b.joints)
    out = []
    with IUVRenderer(b, 224, 224, channels=("iuv", "depth", "face_id", "barycentric")) as r:
        for az, el in [(0, 10), (30, 25), (180, 5), (-40, -5)]:
            fc = frame_camera(make_camera(az, el, 3.0, 50), b.joints, b.vertices)
            f = r.render_frame(b.vertices, fc)
            vis = joint_visibility(fc.joints2d, fc.joints_depth, f.depth, tol)
            out.append((fc, f, vis))
    return out, tol


def test_checks_pass_on_rendered_frames(frames, fake_body) -> None:
    b = fake_body
    items, tol = frames
    for fc, f, vis in items:
        assert vis.sum() >= 10  # most joints of a non-occluded T-pose are visible
        on = check_joints_on_parts(f.iuv, fc.joints2d, vis, b.part_sets)
        assert on.passed and on.failed == 0, on.message
        rep = check_surface_reprojection(f.face_id, f.barycentric, b.vertices, b.faces, fc.K, fc.R, fc.t, depth=f.depth)
        assert rep.passed and rep.worst < 0.05, rep.message
        assert rep.checked == (f.iuv[..., 0] > 0).sum()
        assert check_visibility(vis, fc.joints2d, fc.joints_depth, f.depth, tol).passed
        every = check_frame(f.iuv, f.depth, fc.joints2d, fc.joints_depth, vis, b.part_sets, tol,
                            f.face_id, f.barycentric, b.vertices, b.faces, fc.K, fc.R, fc.t)  # fmt: skip
        assert [r.name for r in every] == ["joints_on_parts", "visibility", "surface_reprojection"]
        assert all(r.passed for r in every)


def test_x_flipped_joints_fail(frames, fake_body) -> None:
    for fc, f, vis in frames[0]:
        flipped = fc.joints2d.copy()
        flipped[:, 0] = 223 - flipped[:, 0]
        res = check_joints_on_parts(f.iuv, flipped, vis, fake_body.part_sets)
        assert not res.passed and res.failed >= 6, res.message


def test_y_flipped_joints_fail(frames, fake_body) -> None:
    for fc, f, vis in frames[0]:
        flipped = fc.joints2d.copy()
        flipped[:, 1] = 223 - flipped[:, 1]
        assert not check_joints_on_parts(f.iuv, flipped, vis, fake_body.part_sets).passed


def test_wrong_camera_or_faces_fail_reprojection(frames, fake_body) -> None:
    b = fake_body
    fc, f, _ = frames[0][0]
    K = fc.K.copy()
    K[0, 2] += 1.0  # principal point off by one pixel
    res = check_surface_reprojection(f.face_id, f.barycentric, b.vertices, b.faces, K, fc.R, fc.t)
    assert not res.passed and 0.9 < res.worst < 1.1
    rolled = f.barycentric[..., [1, 2, 0]]  # corner order mixed up
    assert not check_surface_reprojection(f.face_id, rolled, b.vertices, b.faces, fc.K, fc.R, fc.t).passed
    mirrored = f.face_id[:, ::-1]  # a mirrored label image
    assert not check_surface_reprojection(mirrored, f.barycentric[:, ::-1], b.vertices, b.faces, fc.K, fc.R, fc.t).passed
    bad_depth = f.depth + 0.01
    res = check_surface_reprojection(f.face_id, f.barycentric, b.vertices, b.faces, fc.K, fc.R, fc.t, depth=bad_depth)
    assert not res.passed


def test_visibility_from_depth(frames, fake_body) -> None:
    items, tol = frames
    fc, f, vis = items[0]
    wrong = vis.copy()
    wrong[np.flatnonzero(vis)[:2]] = False
    res = check_visibility(wrong, fc.joints2d, fc.joints_depth, f.depth, tol)
    assert not res.passed and res.failed == 2
    # a joint pushed 30 cm behind the surface is occluded; one outside the image too
    jd = fc.joints_depth.copy()
    j = int(np.flatnonzero(vis)[0])
    jd[j] += 0.3
    assert not joint_visibility(fc.joints2d, jd, f.depth, tol)[j]
    out = fc.joints2d.copy()
    out[j] = [-5, 10]
    assert not joint_visibility(out, fc.joints_depth, f.depth, tol)[j]


def test_side_view_occludes_far_arm(gl_context, fake_body) -> None:
    from mocagen.render.iuv import IUVRenderer

    b = fake_body
    names = list(__import__("render_fakes").JOINT_NAMES)
    fc = frame_camera(make_camera(90, 0, 3.0, 50), b.joints, b.vertices)  # camera on the person's left
    with IUVRenderer(b, 224, 224) as r:
        f = r.render_frame(b.vertices, fc)
    vis = joint_visibility(fc.joints2d, fc.joints_depth, f.depth, joint_depth_tolerance(b.vertices, b.joints))
    for near_side in ("l_hand", "l_knee", "l_hip", "pelvis"):
        assert vis[names.index(near_side)], near_side
    for far_side in ("r_shoulder", "r_elbow", "r_hip", "r_knee"):  # behind the torso / the left leg
        assert not vis[names.index(far_side)], far_side
    # the left arm points at the camera: the elbow is behind the forearm
    assert not vis[names.index("l_elbow")]


def test_joint_part_sets_from_skinning() -> None:
    # two bones: joint 0 owns vertices 0-2 (part 1), joint 1 owns 3-5 (part 4)
    skin_i = np.array([[0, 1]] * 3 + [[1, 0]] * 3)
    skin_w = np.array([[0.9, 0.1]] * 3 + [[0.8, 0.2]] * 3)
    faces = np.array([[0, 1, 2], [3, 4, 5], [2, 3, 4]])
    parts = np.array([1, 4, 4])
    sets = joint_part_sets(skin_i, skin_w, faces, parts, np.array([-1, 0, 1]))
    assert sets == [frozenset({1, 4}), frozenset({1, 4}), frozenset({4})]
