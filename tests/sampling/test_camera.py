"""Camera distributions (mocagen.sampling.camera): ranges, determinism, constant ranges, a
clip's camera and its seed; frame selection (mocagen.sampling.frames)."""

from __future__ import annotations

import numpy as np

from mocagen.sampling.camera import (
    LOOK_AT_HEIGHT_M,
    CameraSpec,
    camera_rng,
    sample_camera,
    sample_clip_camera,
)
from mocagen.sampling.frames import frame_indices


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


def test_clip_camera_seed_follows_per() -> None:
    per_sequence = CameraSpec(per="sequence")
    a = camera_rng(5, per_sequence, "walk.bvh", "body-0").random()
    assert a == camera_rng(5, per_sequence, "walk.bvh", "body-1").random()  # the sequence's bodies share it
    assert a != camera_rng(5, per_sequence, "run.bvh", "body-0").random()
    assert a != camera_rng(6, per_sequence, "walk.bvh", "body-0").random()
    per_clip = CameraSpec(per="clip")
    assert camera_rng(5, per_clip, "walk.bvh", "body-0").random() != camera_rng(5, per_clip, "walk.bvh", "body-1").random()


def test_clip_camera_aims_at_the_path_and_backs_off_a_travelling_root() -> None:
    spec = CameraSpec(distance_m=(4.0, 4.0), elevation_deg=(0.0, 0.0), azimuth_deg=(0.0, 0.0))
    still = np.tile([1.0, 0.0, 2.0], (5, 1))
    cam = sample_clip_camera(np.random.default_rng(0), spec, still, 224)
    np.testing.assert_allclose(cam.center, [1.0, LOOK_AT_HEIGHT_M, 6.0], atol=1e-9)
    walk = np.stack([np.zeros(5), np.zeros(5), np.linspace(-1.0, 1.0, 5)], 1)  # 2 m along z, mean at 0
    cam = sample_clip_camera(np.random.default_rng(0), spec, walk, 224)
    assert cam.distance_m == 5.0  # 4 m from the nearest point of the path: 4 + 1 from its mean
    np.testing.assert_allclose(cam.center, [0.0, LOOK_AT_HEIGHT_M, 5.0], atol=1e-9)


def test_frame_indices_stride_then_cap() -> None:
    assert frame_indices(10, 3).tolist() == [0, 3, 6, 9]
    assert frame_indices(10, 3, 2).tolist() == [0, 3]
    assert frame_indices(10, 1, 20).tolist() == list(range(10))
    assert frame_indices(0, 2).tolist() == []
