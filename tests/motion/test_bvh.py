"""BVH reader: the shared corpus against MANIFEST.md, and synthetic edge cases."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from mocagen.errors import InputFileError
from mocagen.geometry.rotations import euler_to_matrix
from mocagen.motion import clip_world_positions, load_motion
from mocagen.motion.bvh import parse_bvh
from mocagen.motion.kinematics import end_site_positions, forward_kinematics

# file -> (joints, frames, fps, hips/root y at frame 0, frame-0 joint height), file units,
# from ../shared/data/motion/MANIFEST.md; plus the unit the reader must infer.
MANIFEST_BVH = {
    "bvh/cmu_mb/01_01.bvh": (31, 2752, 120, 17.87, 24.79, "cmu"),
    "bvh/cmu_max/131_01.bvh": (31, 994, 120, 16.9, 22.91, "cmu"),
    "bvh/cmu_max/131_03.bvh": (31, 1102, 120, 16.94, 23.1, "cmu"),
    "bvh/bandai/dataset-1_walk_normal_001.bvh": (22, 195, 30, 90.27, 137.73, "cm"),
    "bvh/bandai/dataset-1_bow_normal_001.bvh": (22, 138, 30, 93.99, 141.34, "cm"),
    "bvh/bandai/dataset-1_kick_normal_001.bvh": (22, 358, 30, 86.56, 134.01, "cm"),
    "bvh/bandai/dataset-1_dash_normal_001.bvh": (22, 20, 30, 82.54, 120.34, "cm"),
    "bvh/bandai/dataset-1_dance-short_normal_001.bvh": (22, 1901, 30, 92.9, 139.26, "cm"),
    "bvh/bandai/dataset-2_raise-up-both-hands_normal_001.bvh": (22, 51, 30, 93.04, 140.58, "cm"),
    "bvh/misc/Boxing_Toes.bvh": (21, 3070, 100, 91.75, 153.15, "cm"),
    "bvh/edge/sinusoidal.bvh": (4, 120, 60, 6.0, 5.0, "m"),
    "bvh/edge/bvhio_example.bvh": (18, 2, 30, 35.01, 60.06, "inch"),
    "bvh/edge/pfnn_hierarchy.bvh": (31, 60, 30, 1.0, 1.35, "m"),
}
HUMANS = [k for k in MANIFEST_BVH if "sinusoidal" not in k]


@pytest.mark.parametrize("name", sorted(MANIFEST_BVH))
def test_shared_bvh_matches_manifest(shared_motion, name):
    joints, frames, fps, hips_y, height, unit = MANIFEST_BVH[name]
    clip = load_motion(shared_motion / name)
    assert clip.num_joints == joints
    assert clip.num_frames == frames
    assert clip.rotations.shape == (frames, joints, 3, 3)
    assert clip.fps == fps
    assert clip.meta["units"].startswith(f"inferred: {unit} ")
    assert len(clip.sha256) == 64
    pos = clip_world_positions(clip, slice(0, 1))[0] / clip.unit_scale  # file units
    hips = clip.joint_names.index("Hips") if "Hips" in clip.joint_names else 0
    assert pos[hips, 1] == pytest.approx(hips_y, abs=0.006 * max(1.0, hips_y))
    assert np.ptp(pos[:, 1]) == pytest.approx(height, abs=0.006 * max(1.0, height))
    assert np.isfinite(clip.rotations).all()


@pytest.mark.parametrize("name", HUMANS)
def test_inferred_units_give_human_height(shared_motion, name):
    clip = load_motion(shared_motion / name)
    step = max(1, clip.num_frames // 50)
    world_r, world_p = forward_kinematics(clip.parents, clip.rotations[::step], clip.root_translation[::step],
                                          clip.offsets, None if clip.local_translations is None else clip.local_translations[::step])  # fmt: skip
    sites = end_site_positions(world_r, world_p, clip.meta["end_site_parents"], clip.meta["end_site_offsets"])
    pts = np.concatenate([world_p, sites], axis=1)
    extent_m = float(np.max(np.ptp(pts[..., 1], axis=1)))
    # joint + end-site extent lacks the scalp and soles: ~10% below stature (1.4-2.0 m)
    assert 1.3 <= extent_m <= 2.0


def test_boxing_toes_extra_row_warns(shared_motion, caplog):
    with caplog.at_level(logging.WARNING, logger="mocagen.motion.bvh"):
        clip = load_motion(shared_motion / "bvh/misc/Boxing_Toes.bvh")
    assert clip.num_frames == 3070
    assert "'Frames: 3069' but 3070 data rows" in caplog.text
    assert "Boxing_Toes.bvh" in caplog.text
    assert clip.meta["declared_frames"] == 3069


def test_mixed_rotation_orders(shared_motion):
    clip = load_motion(shared_motion / "bvh/cmu_max/131_01.bvh")
    orders = clip.meta["rotation_orders"]
    assert orders.count("ZXY") == 12 and orders.count("ZYX") == 19


def test_bandai_six_channel_joints(shared_motion):
    clip = load_motion(shared_motion / "bvh/bandai/dataset-1_walk_normal_001.bvh")
    assert clip.local_translations is not None
    assert clip.local_translations.shape == (195, 22, 3)
    # below Hips the position channels hold the bone vectors (cm -> m), nearly constant
    bones = np.linalg.norm(clip.local_translations[:, 2:], axis=-1)
    assert 0.05 < bones.min() and bones.max() < 0.42
    assert np.ptp(bones, axis=0).max() < 1e-3
    # Hips (child of joint_Root) carries the ground-plane motion, about 4 m from the origin
    assert np.linalg.norm(clip.local_translations[0, 1]) == pytest.approx(4.17, abs=0.01)
    assert clip.unit_scale == 0.01


def test_small_bvh_channels_and_fk(small_bvh):
    clip = parse_bvh("small.bvh", small_bvh.encode(), unit_scale=0.01)
    assert clip.joint_names == ["Hips", "Spine", "Head", "Leg"]
    assert clip.parents.tolist() == [-1, 0, 1, 0]
    assert clip.fps == 30.0 and clip.num_frames == 3
    np.testing.assert_allclose(clip.root_translation[:, 1], [0.90, 0.91, 0.92])
    np.testing.assert_allclose(clip.offsets[3], [0.05, -0.40, 0.0])
    # root ZXY: R = Rz(10) Rx(20) Ry(30)
    np.testing.assert_allclose(clip.rotations[0, 0], euler_to_matrix(np.array([10.0, 20, 30]), "ZXY"), atol=1e-12)
    # Spine ZYX frame 1; Leg YZX frame 2
    np.testing.assert_allclose(clip.rotations[1, 1], euler_to_matrix(np.array([40.0, 50, 60]), "ZYX"), atol=1e-12)
    np.testing.assert_allclose(clip.rotations[2, 3], euler_to_matrix(np.array([5.0, -6, 7]), "YZX"), atol=1e-12)
    # Head's position channels replace its OFFSET (0 20 0)
    assert clip.local_translations is not None
    np.testing.assert_allclose(clip.local_translations[:, 2, 1], [0.21, 0.22, 0.23])
    np.testing.assert_allclose(clip.local_translations[:, 3], np.tile([0.05, -0.4, 0], (3, 1)))
    # frame 0 is (root rotation aside) upright: head 0.10 + 0.21 above the root
    pos = clip_world_positions(clip)
    np.testing.assert_allclose(pos[1, 2] - pos[1, 0], clip.rotations[1, 0] @ [0, 0.10, 0]
                               + clip.rotations[1, 0] @ clip.rotations[1, 1] @ [0, 0.22, 0], atol=1e-12)  # fmt: skip
    np.testing.assert_allclose(clip.meta["end_site_offsets"], [[0, 0.05, 0], [0, -0.45, 0]])


def test_small_bvh_infers_cm(small_bvh):
    clip = parse_bvh("small.bvh", small_bvh.encode())
    assert clip.unit_scale == 0.01
    assert clip.meta["units"].startswith("inferred: cm")


def test_layout_variants(small_bvh):
    """CRLF, tabs and spaces, 'Frame Time:' spacing, blank lines after MOTION."""
    text = small_bvh.replace("Frame Time: .0333333", "Frame Time:\t \t0.0333333")
    text = text.replace("MOTION\n", "MOTION\n\n").replace("\n", "\r\n")
    a = parse_bvh("a.bvh", text.encode(), unit_scale=1.0)
    b = parse_bvh("b.bvh", small_bvh.encode(), unit_scale=1.0)
    np.testing.assert_array_equal(a.rotations, b.rotations)
    assert a.fps == 30.0


def test_fps_not_rounded_when_far_from_integer(small_bvh):
    clip = parse_bvh("a.bvh", small_bvh.replace(".0333333", "0.0125").encode(), unit_scale=1.0)
    assert clip.fps == 80.0
    clip = parse_bvh("a.bvh", small_bvh.replace(".0333333", "0.03").encode(), unit_scale=1.0)
    assert clip.fps == pytest.approx(33.3333333)


def test_unit_scale_override(shared_motion):
    clip = load_motion(shared_motion / "bvh/cmu_mb/01_01.bvh", unit_scale=0.05)
    assert clip.unit_scale == 0.05 and clip.meta["units"] == "given"
    assert clip.root_translation[0, 1] == pytest.approx(17.8693 * 0.05)


def test_fewer_rows_than_declared_is_an_error(small_bvh):
    with pytest.raises(InputFileError) as info:
        parse_bvh("short.bvh", small_bvh.replace("Frames: 3", "Frames: 5").encode())
    msg = str(info.value)
    assert msg.startswith("short.bvh:31: expected 5 frame rows") and "found 3 complete rows" in msg


def test_joint_name_with_spaces_and_brace_on_same_line(small_bvh):
    text = small_bvh.replace("JOINT Leg\n\t{", "JOINT Left Leg {")
    clip = parse_bvh("a.bvh", text.encode(), unit_scale=1.0)
    assert clip.joint_names == ["Hips", "Spine", "Head", "Left Leg"]


def test_implausible_inferred_height_warns(shared_motion, caplog):
    with caplog.at_level(logging.WARNING, logger="mocagen.motion.bvh"):
        clip = load_motion(shared_motion / "bvh/edge/sinusoidal.bvh")
    assert clip.unit_scale == 1.0
    assert "sinusoidal.bvh: inferred: m (body height 6.026 file units) gives a body height of 6.03 m" in caplog.text
