import numpy as np

from mocagen.geometry.rotations import (
    axis_angle_to_matrix,
    euler_to_matrix,
    matrix_to_axis_angle,
    matrix_to_quaternion,
    quaternion_to_matrix,
    slerp,
)


def test_axis_angle_round_trip_to_1e_9():
    rng = np.random.default_rng(0)
    aa = rng.normal(size=(2000, 3))
    aa *= (rng.uniform(0, np.pi - 1e-3, 2000) / np.linalg.norm(aa, axis=1))[:, None]
    back = matrix_to_axis_angle(axis_angle_to_matrix(aa))
    assert np.abs(back - aa).max() < 1e-9


def test_matrices_are_rotations():
    m = axis_angle_to_matrix(np.random.default_rng(1).normal(size=(100, 3)) * 2)
    assert np.abs(m @ np.swapaxes(m, -1, -2) - np.eye(3)).max() < 1e-12
    assert np.abs(np.linalg.det(m) - 1).max() < 1e-12


def test_quaternion_round_trip_and_slerp_midpoint():
    m = axis_angle_to_matrix(np.random.default_rng(2).normal(size=(50, 3)))
    q = matrix_to_quaternion(m)
    assert np.abs(quaternion_to_matrix(q) - m).max() < 1e-12
    a = matrix_to_quaternion(axis_angle_to_matrix(np.array([0.0, 0.0, 0.0])))
    b = matrix_to_quaternion(axis_angle_to_matrix(np.array([0.0, 1.2, 0.0])))
    mid = matrix_to_axis_angle(quaternion_to_matrix(slerp(a, b, 0.5)))
    assert np.allclose(mid, [0.0, 0.6, 0.0], atol=1e-12)


def test_euler_order_is_intrinsic_product():
    ang = np.array([30.0, -40.0, 75.0])
    rz = axis_angle_to_matrix(np.array([0, 0, np.deg2rad(30.0)]))
    rx = axis_angle_to_matrix(np.array([np.deg2rad(-40.0), 0, 0]))
    ry = axis_angle_to_matrix(np.array([0, np.deg2rad(75.0), 0]))
    assert np.abs(euler_to_matrix(ang, "ZXY") - rz @ rx @ ry).max() < 1e-12
