"""Camera model, projection and per-frame framing (pure numpy)."""

from __future__ import annotations

import numpy as np
import pytest

from mocagen.errors import RenderError
from mocagen.geometry.projection import (
    crop_intrinsics,
    fit_weak_perspective,
    frame_camera,
    frame_cameras,
    make_camera,
    project,
    weak_perspective_project,
)
from mocagen.sampling.camera import sample_camera


def _body(rng: np.random.Generator, n: int = 400) -> np.ndarray:
    return rng.normal(size=(n, 3)) * [0.25, 0.45, 0.15] + [0.0, 1.0, 0.0]


def test_frontal_camera_axes() -> None:
    cam = make_camera(0, 0, 5, 45, image_size=(1000, 1000))
    np.testing.assert_allclose(cam.center, [0, 1, 5], atol=1e-12)
    np.testing.assert_allclose(cam.R @ cam.R.T, np.eye(3), atol=1e-12)
    uv, z = project(np.array([[0.3, 1, 0], [-0.3, 1, 0], [0, 1.8, 0]]), cam.K, cam.R, cam.t)
    # person's left (+X) appears on the image right; up is smaller v; depth is the distance
    assert uv[0, 0] > 499.5 > uv[1, 0]
    assert uv[2, 1] < 499.5
    np.testing.assert_allclose(z, 5.0)
    assert np.linalg.det(cam.R) == pytest.approx(1.0)


def test_azimuth_90_sees_left_side() -> None:
    cam = make_camera(90, 0, 4, 45)
    np.testing.assert_allclose(cam.center, [4, 1, 0], atol=1e-12)
    # from the person's left, their front (+Z) is on the image right... (camera looks along -X)
    uv, _ = project(np.array([[0, 1, 0.2], [0, 1, -0.2]]), cam.K, cam.R, cam.t)
    assert uv[0, 0] < uv[1, 0]  # the body's front is image-left when seen from its left side


def test_frame_camera_person_height_and_crop_mapping() -> None:
    rng = np.random.default_rng(0)
    V = _body(rng)
    for seed in range(10):
        cam = sample_camera(np.random.default_rng(seed))
        fc = frame_camera(cam, V[:20], V)
        uv, _ = project(V, fc.K, fc.R, fc.t)
        extent = (uv.max(0) - uv.min(0)).max()
        assert extent == pytest.approx(cam.person_px, abs=1e-4)  # box from float32 projections
        centre = (uv.max(0) + uv.min(0)) / 2
        np.testing.assert_allclose(centre, [111.5, 111.5], atol=1e-4)
        # crop K relates to the full-frame K through the box
        full, _ = project(V[:5], cam.K, cam.R, cam.t)
        s = 224 / (fc.box[2] - fc.box[0])
        np.testing.assert_allclose(uv[:5], s * (full - fc.box[:2]) - 0.5, atol=1e-6)
        assert fc.box[2] - fc.box[0] == pytest.approx(fc.box[3] - fc.box[1])


def test_weak_perspective_fit() -> None:
    V = _body(np.random.default_rng(1))
    J = V[:30]
    # orthographic: weak perspective is exact
    cam = make_camera(30, 10, 5, 40, projection="orthographic")
    fc = frame_camera(cam, J, V)
    assert fc.wp_residual_px < 1e-6
    X = (J - J[1]) @ cam.R.T
    np.testing.assert_allclose(weak_perspective_project(fc.weak_perspective, X, 224), fc.joints2d, atol=1e-6)
    # perspective from far away: small residual; from close: larger
    far = frame_camera(make_camera(30, 10, 30, 10), J, V).wp_residual_px
    near = frame_camera(make_camera(30, 10, 1.5, 90), J, V).wp_residual_px
    assert far < 0.5 < near
    assert fc.weak_perspective[0] > 0


def test_crop_intrinsics_maps_edges() -> None:
    K = np.array([[1000.0, 0, 960], [0, 1000, 540], [0, 0, 1]])
    box = np.array([100.0, 50.0, 500.0, 450.0])
    Kc = crop_intrinsics(K, box, 200)
    # the full-frame point at the box's top-left edge maps to crop (-0.5, -0.5)
    x = np.linalg.solve(K, [100.0, 50.0, 1.0])
    np.testing.assert_allclose((Kc @ x)[:2], [-0.5, -0.5], atol=1e-9)


def test_errors() -> None:
    V = _body(np.random.default_rng(2))
    with pytest.raises(RenderError, match="from the camera"):
        frame_camera(make_camera(0, 0, 0.3, 45), V[:5], V)


def test_frame_record() -> None:
    V = _body(np.random.default_rng(4))
    rec = frame_camera(make_camera(10, 5, 4, 45), V[:5], V).to_record()
    assert {k: v.shape for k, v in rec.items()} == {
        "K": (3, 3), "R": (3, 3), "t": (3,), "box": (4,), "weak_perspective": (3,), "wp_residual_px": (),
    }  # fmt: skip
    assert all(v.dtype == np.float32 for v in rec.values())


def test_weak_perspective_closed_form_equals_lstsq() -> None:
    rng = np.random.default_rng(7)
    X = rng.normal(size=(24, 3))
    x_n = 0.8 * X[:, :2] + [0.1, -0.2] + rng.normal(scale=0.05, size=(24, 2))
    sol, rms = fit_weak_perspective(X, x_n)
    A = np.zeros((48, 3))
    A[0::2, 0], A[1::2, 0], A[0::2, 1], A[1::2, 2] = X[:, 0], X[:, 1], 1.0, 1.0
    want, *_ = np.linalg.lstsq(A, x_n.reshape(-1), rcond=None)
    np.testing.assert_allclose(sol, want, atol=1e-12)
    assert sol[0] == pytest.approx(0.8, abs=0.05)
    assert rms == pytest.approx(np.sqrt(np.mean(np.sum((A @ want - x_n.reshape(-1)).reshape(24, 2) ** 2, axis=1))), rel=1e-12)


@pytest.mark.parametrize("projection", ["perspective", "orthographic"])
def test_frame_cameras_batch_equals_single_frames(projection: str) -> None:
    rng = np.random.default_rng(8)
    V = np.stack([_body(rng) + [0.1 * k, 0.0, -0.2 * k] for k in range(5)])
    J = V[:, :20]
    cam = make_camera(30, 10, 4, 45, projection=projection)
    batch = frame_cameras(cam, J, V, out_size=128)
    assert len(batch) == 5
    for k, got in enumerate(batch):
        want = frame_camera(cam, J[k], V[k], out_size=128)
        for name in ("K", "box", "weak_perspective", "joints2d", "joints_depth"):
            np.testing.assert_allclose(getattr(got, name), getattr(want, name), rtol=1e-12, atol=1e-9)
        assert got.wp_residual_px == pytest.approx(want.wp_residual_px, abs=1e-9)
        uv, _ = project(V[k], got.K, cam.R, cam.t, projection)
        # the box's longer side is person_px of the crop, centred on the body
        extent = uv.max(axis=0) - uv.min(axis=0)
        assert extent.max() == pytest.approx(cam.person_px, rel=1e-5)
        np.testing.assert_allclose((uv.max(axis=0) + uv.min(axis=0)) / 2, [63.5, 63.5], atol=1e-4)
