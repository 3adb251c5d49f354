"""Camera distributions (mocagen.sampling.camera): ranges, determinism, constant ranges."""

from __future__ import annotations

import numpy as np

from mocagen.sampling.camera import CameraSpec, sample_camera


def test_sample_camera_ranges_and_determinism() -> None:
    spec = CameraSpec(elevation_deg=(5.0, 20.0), distance_m=(3.0, 4.0), person_px=(150.0, 180.0))
    cams = [sample_camera(np.random.default_rng(s), spec) for s in range(50)]
    d = np.array([np.linalg.norm(c.center - [0, 1, 0]) for c in cams])
    assert d.min() >= 3 - 1e-9 and d.max() <= 4 + 1e-9
    el = np.array([c.elevation_deg for c in cams])
    assert el.min() >= 5 and el.max() <= 20
    assert all(c.center[1] > 1.0 for c in cams)  # positive elevation: above the look-at point
    a = sample_camera(np.random.default_rng(7), spec)
    b = sample_camera(np.random.default_rng(7), spec)
    np.testing.assert_array_equal(a.R, b.R)
    assert a.person_px == b.person_px


def test_constant_range_and_scaled_person_px() -> None:
    # bad distributions (fov, ranges, unknown keys) are refused where the recipe is loaded:
    # tests/recipe/test_limits.py; a constant range draws nothing from the generator
    spec = CameraSpec(fov_deg=(40.0, 50.0), distance_m=(5.0, 5.0), projection="orthographic")
    cam = sample_camera(np.random.default_rng(3), spec, out_size=112)
    assert cam.distance_m == 5.0 and cam.projection == "orthographic" and cam.out_size == 112
    assert 150 * 112 / 224 <= cam.person_px <= 180 * 112 / 224  # person_px None: scaled to the crop
