"""The derived template against anny itself and against the bounds of mocagen.body.check."""

import numpy as np
import pytest

from mocagen.body.skeleton import JOINT_INDEX, PARENTS


def test_template_check_passes(template):
    from mocagen.body.check import check_template

    report = check_template(template, n_heldout=0)  # figures from the build record; the CLI recomputes
    failed = [(c.name, c.value, c.bound) for c in report.checks if not c.ok]
    assert not failed, failed
    rm = template.meta["pca_heldout_rmse_mm"]
    assert 5.0 <= rm["10"] <= 12.0 and rm["50"] < 3.4


def test_skinning_matches_anny_within_1mm():
    """Our FK + merged-weight LBS against anny's own kinematics and skinning of the same
    body in the same pose (anny bones merged into a joint follow it rigidly)."""
    pytest.importorskip("anny")

    from mocagen.body import anny_source as S
    from mocagen.body.derive import top_k_weights
    from mocagen.body.lbs import forward_kinematics, skin_vertices, skinning_operator
    from mocagen.geometry.rotations import axis_angle_to_matrix

    a = S.load_anny()
    c = S.blend_coefficients(a, np.array([[0.3, 0.8, 0.6, 0.7, 0.4, 0.5]]), np.zeros((1, 254)))
    v, h = S.rest_bodies(a, c)
    J = S.joint_positions(a, v, h)[0]
    W = S.merged_skin_weights(a)
    idx, w = top_k_weights(W, 8)
    rng = np.random.default_rng(0)
    theta = rng.normal(0.0, 0.4, (6, 58, 3))
    # Our toe-base joint pivots all five toes about their mean base; anny pivots each toe
    # about its own base, so the feet stay at rest in this comparison.
    theta[:, [JOINT_INDEX["left_foot"], JOINT_INDEX["right_foot"]]] = 0.0
    G = forward_kinematics(axis_angle_to_matrix(theta), J, PARENTS, rng.normal(0, 0.3, (6, 3)))
    ours = skin_vertices(skinning_operator(idx, w, v[0], 58), G, J)
    theirs = S.anny_posed_vertices(a, c, G[..., :3, :3], G[:, JOINT_INDEX["pelvis"], :3, 3])
    err_mm = np.linalg.norm(ours - theirs, axis=-1) * 1000
    assert err_mm.max() < 1.0, err_mm.max()
    # and the pose really moved the body (the comparison is not trivially at rest)
    assert np.linalg.norm(ours - v[0], axis=-1).max() > 0.3


def test_merged_weights_sum_to_one_and_cover_every_bone():
    pytest.importorskip("anny")
    from mocagen.body import anny_source as S

    a = S.load_anny()
    W = S.merged_skin_weights(a)
    assert np.abs(W.sum(1) - 1).max() < 1e-9
    assert W[:, 0].max() == 0.0 and W[:, JOINT_INDEX["head_top"]].max() == 0.0  # end joints carry no skin
    assert (W > 0).sum(1).max() <= 8  # so top-8 storage is lossless
