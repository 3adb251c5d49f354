"""The torch FK + LBS port against mocagen.body.lbs.pose_body."""

from __future__ import annotations

import numpy as np
import torch

from mocagen.body.lbs import pose_body
from mocagen.geometry.rotations import axis_angle_to_matrix as aa2m_np
from mocagen.train.body_torch import BodyModel
from mocagen.train.rotations_torch import axis_angle_to_matrix, matrix_to_rot6d, rot6d_to_matrix


def _random_pose(rng, T, nb):
    theta = rng.normal(scale=0.4, size=(T, 58, 3))
    theta[0, 3] = 0.0  # one exact zero rotation (Taylor branch)
    beta = rng.normal(size=nb)
    trans = rng.normal(scale=0.3, size=(T, 3))
    return theta, beta, trans


def _compare(template, T=4, seed=0):
    rng = np.random.default_rng(seed)
    theta, beta, trans = _random_pose(rng, T, template.num_betas)
    ref = pose_body(template, theta, beta, trans)
    body = BodyModel(template).double()
    rot = axis_angle_to_matrix(torch.as_tensor(theta))
    v, j = body(rot, torch.as_tensor(beta).expand(T, -1), torch.as_tensor(trans))
    return np.abs(v.numpy() - ref.vertices).max(), np.abs(j.numpy() - ref.joints).max(), ref


def test_fk_lbs_matches_numpy_synthetic(synth_template):
    dv, dj, ref = _compare(synth_template)
    assert ref.vertices.std() > 0.1  # posed, not degenerate
    assert dv < 1e-5 and dj < 1e-5, (dv, dj)


def test_fk_lbs_matches_numpy_real_template(template):
    dv, dj, _ = _compare(template, T=2, seed=1)
    assert dv < 1e-5 and dj < 1e-5, (dv, dj)


def test_float32_within_1e5(synth_template):
    rng = np.random.default_rng(3)
    theta, beta, trans = _random_pose(rng, 3, 50)
    ref = pose_body(synth_template, theta, beta, trans)
    body = BodyModel(synth_template)
    rot = axis_angle_to_matrix(torch.as_tensor(theta, dtype=torch.float32))
    v, _ = body(rot, torch.as_tensor(beta, dtype=torch.float32).expand(3, -1), torch.as_tensor(trans).float())
    assert np.abs(v.numpy() - ref.vertices).max() < 1e-5


def test_rotations_agree_with_numpy():
    rng = np.random.default_rng(0)
    aa = rng.normal(size=(100, 3)) * 1.5
    m = axis_angle_to_matrix(torch.as_tensor(aa)).numpy()
    assert np.abs(m - aa2m_np(aa)).max() < 1e-12
    back = rot6d_to_matrix(matrix_to_rot6d(torch.as_tensor(m))).numpy()
    assert np.abs(back - m).max() < 1e-10
    # 6-D of a non-orthogonal input still gives a rotation
    r = rot6d_to_matrix(torch.as_tensor(rng.normal(size=(50, 6))))
    eye = r.transpose(-1, -2) @ r
    assert torch.allclose(eye, torch.eye(3, dtype=eye.dtype).expand_as(eye), atol=1e-10)
    assert torch.allclose(torch.linalg.det(r), torch.ones(50, dtype=r.dtype))


def test_gradients_flow(synth_template):
    body = BodyModel(synth_template)
    d6 = torch.zeros(2, 58, 6)
    d6[..., 0] = 1
    d6[..., 4] = 1
    d6.requires_grad_(True)
    beta = torch.zeros(2, 50, requires_grad=True)
    v, _ = body(rot6d_to_matrix(d6), beta)
    v[:, :, 0].sum().backward()
    assert torch.isfinite(d6.grad).all() and d6.grad.abs().sum() > 0
    assert beta.grad.abs().sum() > 0
