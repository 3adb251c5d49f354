"""The IUV pass and its checks on the real body template (skipped until it is built)."""

from __future__ import annotations

import numpy as np
import pytest
from render_fakes import boundary_band, rasterize_reference

from mocagen.geometry.projection import frame_camera, make_camera
from mocagen.render.groundtruth import (
    check_joints_on_parts,
    check_surface_reprojection,
    joint_depth_tolerance,
    joint_part_sets,
    joint_visibility,
)

pytestmark = pytest.mark.gl


@pytest.fixture(scope="module")
def body(request):
    """(template, posed vertices (3, V, 3), joints (3, 58, 3)): rest pose and two random poses."""
    from mocagen.body.template import default_template_path

    if not default_template_path().exists():  # never trigger a template build from here
        pytest.skip(f"no body template at {default_template_path()}")
    template = request.getfixturevalue("template")
    from mocagen.body.lbs import pose_body

    rng = np.random.default_rng(3)
    theta = np.zeros((3, 58, 3))
    theta[1:, 1:] = rng.normal(scale=0.25, size=(2, 57, 3))
    posed = pose_body(template, theta, rng.normal(size=10), np.zeros((3, 3)))
    return template, posed.vertices, posed.joints


@pytest.fixture(scope="module")
def renderer(gl_context, body):
    from mocagen.render.iuv import IUVRenderer

    with IUVRenderer(body[0], 224, 224, channels=("iuv", "depth", "face_id", "barycentric")) as r:
        yield r


def test_split_mesh_of_template(body) -> None:
    from mocagen.render.mesh import as_render_mesh

    t = body[0]
    m = as_render_mesh(t)
    assert t.num_vertices <= m.num_vertices <= 3 * len(t.faces)
    np.testing.assert_array_equal(m.vertex_index[m.faces], t.faces[m.face_order])
    np.testing.assert_array_equal(m.uv[m.faces], t.corner_uv[m.face_order])


@pytest.mark.parametrize("pose,az,el", [(0, 0, 5), (0, 180, 5), (1, 40, 20), (2, -70, -5)])
def test_template_gl_matches_reference(renderer, body, pose, az, el) -> None:
    t, V, J = body
    fc = frame_camera(make_camera(az, el, 4.0, 45), J[pose], V[pose])
    f = renderer.render_frame(V[pose], fc)
    ref = rasterize_reference(V[pose], t.faces, t.face_parts, t.corner_uv, fc.K, fc.R, fc.t, 224, 224)
    parts, ref_parts = f.iuv[..., 0], ref["I"]
    assert (ref_parts > 0).sum() > 3000
    assert (parts == ref_parts)[~boundary_band(ref_parts)].mean() >= 0.995
    same = (parts == ref_parts) & (ref_parts > 0)
    du = np.abs(f.iuv[..., 1].astype(int) - np.rint(ref["U"] * 255))
    dv = np.abs(f.iuv[..., 2].astype(int) - np.rint(ref["V"] * 255))
    # off occluding contours (posed limbs in front of the same part) U, V agree within 1/255
    inner = same & ~boundary_band(ref_parts, ref["z"])
    assert du[inner].max() <= 1 and dv[inner].max() <= 1
    assert np.abs(f.depth - ref["z"])[inner].max() < 1e-4
    # and on them only a few pixels pick the other surface
    assert ((du > 1) | (dv > 1))[same].sum() <= max(3, 0.001 * same.sum())
    rep = check_surface_reprojection(f.face_id, f.barycentric, V[pose], t.faces, fc.K, fc.R, fc.t, depth=f.depth)
    assert rep.passed and rep.worst < 0.1, rep.message


def test_template_parts_sides_and_checks(renderer, body) -> None:
    t, V, J = body
    sets = joint_part_sets(t.skin_indices, t.skin_weights, t.faces, t.face_parts, t.parents)
    tol = joint_depth_tolerance(t.vertices, t.joint_template)
    seen = set()
    for az in (0, 180):
        fc = frame_camera(make_camera(az, 5, 4.0, 45), J[0], V[0])
        f = renderer.render_frame(V[0], fc)
        seen |= set(np.unique(f.iuv[..., 0]).tolist())
        vis = joint_visibility(fc.joints2d, fc.joints_depth, f.depth, tol)
        assert vis.sum() >= 20
        res = check_joints_on_parts(f.iuv, fc.joints2d, vis, sets)
        assert res.passed, res.message
        flipped = fc.joints2d.copy()
        flipped[:, 0] = 223 - flipped[:, 0]
        assert not check_joints_on_parts(f.iuv, flipped, vis, sets).passed
    assert seen == set(range(25))  # front + back views show every part
    # frontal view: the person's left hand (4) is on the image right of the right hand (3)
    fc = frame_camera(make_camera(0, 5, 4.0, 45), J[0], V[0])
    parts = renderer.render_frame(V[0], fc).iuv[..., 0]
    assert np.nonzero(parts == 4)[1].mean() > np.nonzero(parts == 3)[1].mean()


def test_template_culling_is_exact(gl_context, body) -> None:
    from mocagen.render.iuv import IUVRenderer

    t, V, J = body
    fc = frame_camera(make_camera(25, 10, 4.0, 45), J[1], V[1])
    with IUVRenderer(t, 224, 224) as a, IUVRenderer(t, 224, 224, cull=False) as b:
        fa, fb = a.render_frame(V[1], fc), b.render_frame(V[1], fc)
    assert (fa.iuv != fb.iuv).any(-1).sum() <= 5


def test_template_visibility_front_and_side(renderer, body) -> None:
    from mocagen.body.skeleton import JOINT_INDEX

    t, V, J = body
    tol = joint_depth_tolerance(V[0], J[0])  # pose 0 is the shaped body at rest
    assert tol.min() >= 0.03 and tol.max() <= 0.30
    body_joints = ["pelvis", "spine1", "spine2", "spine3", "spine4", "left_hip", "right_hip", "left_knee",
                   "right_knee", "left_ankle", "right_ankle", "left_shoulder", "right_shoulder",
                   "left_elbow", "right_elbow"]  # fmt: skip

    def visible(az: float) -> dict[str, bool]:
        fc = frame_camera(make_camera(az, 5, 4.0, 45), J[0], V[0])
        f = renderer.render_frame(V[0], fc)
        vis = joint_visibility(fc.joints2d, fc.joints_depth, f.depth, tol)
        return {n: bool(vis[JOINT_INDEX[n]]) for n in JOINT_INDEX}

    front = visible(0)
    assert all(front[n] for n in body_joints), [n for n in body_joints if not front[n]]
    left = visible(90)  # camera on the person's left: the right limbs are behind the body
    assert left["left_knee"] and left["left_elbow"]
    assert not left["right_knee"] and not left["right_elbow"] and not left["right_ankle"]


def test_template_checks_on_random_poses_and_cameras(gl_context, body) -> None:
    from mocagen.body.lbs import pose_body
    from mocagen.render.iuv import IUVRenderer
    from mocagen.sampling.camera import CameraSpec, sample_camera

    t = body[0]
    rng = np.random.default_rng(11)
    n = 6
    theta = np.zeros((n, 58, 3))
    theta[:, 1:] = rng.normal(scale=0.2, size=(n, 57, 3))
    beta = rng.normal(size=10)
    posed = pose_body(t, theta, beta, np.zeros((n, 3)))
    sets = joint_part_sets(t.skin_indices, t.skin_weights, t.faces, t.face_parts, t.parents)
    tol = joint_depth_tolerance(t.shaped_vertices(beta), t.rest_joints(beta))
    with IUVRenderer(t, 224, 224, channels=("iuv", "depth", "face_id", "barycentric")) as r:
        for i in range(n):
            cam = sample_camera(np.random.default_rng(200 + i), CameraSpec())
            fc = frame_camera(cam, posed.joints[i], posed.vertices[i])
            f = r.render_frame(posed.vertices[i], fc)
            vis = joint_visibility(fc.joints2d, fc.joints_depth, f.depth, tol)
            assert vis.sum() >= 20
            on = check_joints_on_parts(f.iuv, fc.joints2d, vis, sets)
            assert on.passed and on.failed <= 1, on.message
            rep = check_surface_reprojection(f.face_id, f.barycentric, posed.vertices[i], t.faces, fc.K, fc.R, fc.t, depth=f.depth)
            assert rep.passed, rep.message
            flipped = fc.joints2d.copy()
            flipped[:, 0] = 223 - flipped[:, 0]
            assert not check_joints_on_parts(f.iuv, flipped, vis, sets).passed
