import numpy as np

from mocagen.body.lbs import pose_body
from mocagen.body.skeleton import JOINT_INDEX, PARENTS


def _descendants(j: int) -> set[int]:
    out = {j}
    for i in range(j + 1, 58):
        if PARENTS[i] in out:
            out.add(i)
    return out


def test_zero_pose_is_the_rest_body(template):
    posed = pose_body(template, np.zeros((1, 58, 3)))
    assert np.abs(posed.vertices[0] - template.vertices).max() < 1e-5
    assert np.abs(posed.joints[0] - template.joint_template).max() < 1e-5


def test_rotating_an_elbow_moves_only_its_subtree(template):
    theta = np.zeros((1, 58, 3))
    j = JOINT_INDEX["left_elbow"]
    theta[0, j] = [0.0, 0.0, 1.0]
    posed = pose_body(template, theta)
    moved = np.linalg.norm(posed.joints[0] - template.joint_template, axis=1) > 1e-6
    assert set(np.flatnonzero(moved)) == _descendants(j) - {j}
    # bone lengths are preserved (rigid transforms)
    rest = template.joint_template
    for i in _descendants(j) - {j}:
        p = PARENTS[i]
        assert abs(np.linalg.norm(posed.joints[0, i] - posed.joints[0, p]) - np.linalg.norm(rest[i] - rest[p])) < 1e-5


def test_root_translation_and_heading(template):
    theta = np.zeros((2, 58, 3))
    theta[1, 0] = [0.0, np.pi / 2, 0.0]  # quarter turn about +Y
    trans = np.array([[0.5, 0.0, -1.0], [0.0, 0.0, 0.0]])
    posed = pose_body(template, theta, root_translation=trans)
    assert np.abs(posed.vertices[0] - (template.vertices + trans[0])).max() < 1e-5
    # the face looks along +Z; a +90 degree yaw about +Y turns it to +X
    nose_rest = np.asarray(template.coco17_regressor @ template.vertices)[0]
    nose = np.asarray(template.coco17_regressor @ posed.vertices[1])[0]
    assert nose_rest[2] > 0.1
    assert abs(nose[0] - nose_rest[2]) < 1e-4 and abs(nose[2] + nose_rest[0]) < 1e-4


def test_shape_changes_skeleton_consistently(template):
    beta = np.zeros(50)
    beta[0] = 2.0
    j0, j1 = template.rest_joints(None), template.rest_joints(beta)
    v1 = template.shaped_vertices(beta)
    assert np.abs(np.asarray(template.joint_regressor @ v1.astype(np.float64)) - j1).max() < 1e-4
    assert np.linalg.norm(j1 - j0, axis=1).max() > 0.005  # the first component really changes the body


def test_fused_float32_skinning_matches_a_float64_reference(template):
    """ShapedBody's fused float32 operator against plain per-vertex LBS in float64."""
    from mocagen.body.lbs import ShapedBody

    rng = np.random.default_rng(4)
    beta = rng.normal(size=50)
    theta = rng.normal(0.0, 0.5, (5, 58, 3))
    trans = rng.normal(0.0, 1.0, (5, 3))
    body = ShapedBody(template, beta)
    posed = body.pose(theta, trans)
    G = body.world(theta, trans)
    A = G.copy()
    A[..., :3, 3] -= np.einsum("tjab,jb->tja", G[..., :3, :3], body.rest_joints)
    W = template.skin_matrix.toarray()  # (V, 58)
    blended = np.einsum("vj,tjab->tvab", W, A)
    v = body.rest_vertices.astype(np.float64)
    ref = np.einsum("tvab,vb->tva", blended[..., :3, :3], v) + blended[..., :3, 3]
    assert np.abs(posed.vertices - ref).max() < 2e-5  # metres
    assert np.abs(posed.joints - G[..., :3, 3]).max() < 1e-5
