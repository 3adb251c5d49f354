"""FBX reader (ufbx in a child process) on the shared corpus, checked against ufbx's
own evaluate_scene world transforms."""

from __future__ import annotations

import numpy as np
import pytest

from mocagen.errors import InputFileError
from mocagen.motion import load_motion
from mocagen.motion.kinematics import forward_kinematics

# file -> (frames, fps, metres per file unit), from ../shared/data/motion/MANIFEST.md
MANIFEST_FBX = {
    "fbx/mixamo_noskin/Walking.fbx": (24, 24, 0.01),
    "fbx/mixamo_noskin/Jump.fbx": (36, 24, 0.01),
    "fbx/mixamo_noskin/Running.fbx": (13, 24, 0.01),
    "fbx/mixamo_noskin/Sit_To_Stand.fbx": (69, 30, 0.01),
    "fbx/mixamo_noskin/Hit_To_Head.fbx": (62, 24, 0.01),
    "fbx/mixamo_noskin/Thriller_Idle.fbx": (260, 60, 0.01),
    "fbx/mixamo_noskin/Waving.fbx": (77, 24, 0.01),
    "fbx/mixamo_noskin_prefixed/jog_forward.fbx": (26, 30, 0.01),
    "fbx/mixamo_skin/Standard_Walk.fbx": (36, 30, 1.0),
    "fbx/mixamo_skin/Start_Walking.fbx": (118, 60, 1.0),
    "fbx/mixamo_skin/Unarmed_Idle.fbx": (58, 30, 1.0),
    "fbx/threejs/mixamo.fbx": (506, 30, 0.01),
}


@pytest.mark.parametrize("name", sorted(MANIFEST_FBX))
def test_shared_fbx_matches_manifest_and_ufbx(fbx_clip, name):
    frames, fps, unit = MANIFEST_FBX[name]
    clip = fbx_clip(name)
    assert clip.meta["ufbx_world_frames"].tolist() == sorted({*range(0, frames, 4), frames - 1})
    assert clip.num_joints == 65 and clip.num_frames == frames and clip.fps == fps
    assert clip.unit_scale == unit and clip.up_axis == "y"
    assert clip.joint_names[0].endswith(":Hips") and clip.joint_names[0].startswith("mixamorig")
    assert (clip.parents[1:] < np.arange(1, 65)).all() and clip.parents[0] == -1
    # FK of the SourceClip equals ufbx's own world transforms (file units)
    sel = clip.meta["ufbx_world_frames"]
    world = clip.meta["ufbx_world"]
    local_t = None if clip.local_translations is None else clip.local_translations[sel]
    rot, pos = forward_kinematics(clip.parents, clip.rotations[sel], clip.root_translation[sel], clip.offsets, local_t)
    np.testing.assert_allclose(pos / unit, world[..., :3, 3], atol=1e-6, rtol=0)
    ufbx_rot = world[..., :3, :3] / np.linalg.norm(world[..., :3, :3], axis=-2, keepdims=True)  # drop ~1e-7 scale keys
    np.testing.assert_allclose(rot, ufbx_rot, atol=1e-6, rtol=0)
    # plausible human in metres: rest (T-pose) height 1.4-2.0 m, hips 0.8-1.1 m above the toes
    _, rest = forward_kinematics(clip.parents, clip.rest_rotations[None], clip.offsets[:1], clip.offsets)
    assert 1.4 <= np.ptp(rest[0, :, 1]) <= 2.0
    assert 0.8 <= rest[0, 0, 1] - rest[0, :, 1].min() <= 1.1


def test_threejs_picks_stack_with_curves(fbx_clip):
    clip = fbx_clip("fbx/threejs/mixamo.fbx")
    assert clip.meta["stack"] == "mixamo.com"
    names = [s["name"] for s in clip.meta["stacks"]]
    assert names == ["Take 001", "mixamo.com"]
    assert "IGNORE_PARENT_SCALE" in clip.meta["inherit_modes"]
    assert clip.meta["skinned"] is True


def test_prefixed_bones_kept(fbx_clip):
    clip = fbx_clip("fbx/mixamo_noskin_prefixed/jog_forward.fbx")
    assert all(n.startswith("mixamorig5:") for n in clip.joint_names)
    # root motion about 1.93 m (MANIFEST)
    travel = np.linalg.norm(clip.root_translation[-1, [0, 2]] - clip.root_translation[0, [0, 2]])
    assert travel == pytest.approx(1.93, abs=0.1)


def test_unit_scale_override_fbx(shared_motion, fbx_clip):
    clip = load_motion(shared_motion / "fbx/mixamo_noskin/Running.fbx", unit_scale=0.02)
    ref = fbx_clip("fbx/mixamo_noskin/Running.fbx")
    np.testing.assert_allclose(clip.offsets, ref.offsets * 2)
    assert clip.meta["units"] == "given" and ref.meta["units"] == "file: unit_meters 0.01"


def test_corrupt_samba_names_file_and_damage(shared_motion):
    path = shared_motion / "fbx/expected_failure/Samba_Dancing_corrupt.fbx"
    with pytest.raises(InputFileError) as info:
        load_motion(path)
    msg = str(info.value)
    assert msg.startswith(str(path)) and "Bad DEFLATE data" in msg and "damaged" in msg


def _fake_child(tmp_path, body: str) -> str:
    script = tmp_path / "child.py"
    script.write_text(body)
    return str(script)


@pytest.mark.parametrize(
    ("body", "expected"),
    [
        ("import os, signal\nos.kill(os.getpid(), signal.SIGSEGV)\n", "the ufbx reader crashed (signal 11)"),
        ("import sys\nsys.exit(7)\n", "the ufbx reader exited with status 7 and no result"),
        ("import time\ntime.sleep(30)\n", "expected ufbx to read the file within 0.5 s, found no result (timed out)"),
    ],
)
def test_child_crash_and_timeout_become_input_errors(shared_motion, tmp_path, monkeypatch, body, expected):
    import mocagen.motion.fbx as fbx

    monkeypatch.setattr(fbx, "CHILD_SCRIPT", _fake_child(tmp_path, body))
    path = shared_motion / "fbx/mixamo_noskin/Running.fbx"
    with pytest.raises(InputFileError) as info:
        fbx.load_fbx(path, timeout_s=0.5 if "sleep" in body else 30)
    assert str(info.value).startswith(str(path)) and expected in str(info.value)


def test_strip_prefix():
    from mocagen.motion import strip_prefix

    assert strip_prefix("mixamorig:Hips") == "Hips"
    assert strip_prefix("mixamorig5:LeftArm") == "LeftArm"
    assert strip_prefix("mixamorig_Spine1") == "Spine1"
    assert strip_prefix("mixamorig1_Head") == "Head"
    assert strip_prefix("Character1:mixamorig:Neck") == "Neck"
    assert strip_prefix("LeftUpLeg") == "LeftUpLeg"


# MANIFEST.md notes, metres: (rest hips y, rest height, min hips y, max hips y, ground travel)
MANIFEST_FBX_NOTES = {
    "fbx/mixamo_noskin/Jump.fbx": (None, None, None, 1.73, None),
    "fbx/mixamo_noskin/Sit_To_Stand.fbx": (None, None, 0.50, 0.90, None),
    "fbx/mixamo_noskin/Thriller_Idle.fbx": (1.03, 1.84, None, None, None),
    "fbx/mixamo_skin/Standard_Walk.fbx": (0.963, None, None, None, None),
    "fbx/threejs/mixamo.fbx": (None, None, 0.77, None, None),
    "fbx/mixamo_skin/Start_Walking.fbx": (None, None, None, None, 1.78),
}


@pytest.mark.parametrize("name", sorted(MANIFEST_FBX_NOTES))
def test_fbx_numbers_from_manifest_notes(fbx_clip, name):
    rest_hips, rest_height, hips_min, hips_max, travel = MANIFEST_FBX_NOTES[name]
    clip = fbx_clip(name)
    _, rest = forward_kinematics(clip.parents, clip.rest_rotations[None], clip.offsets[:1], clip.offsets)
    hips_y = clip.root_translation[:, 1]
    checks = [
        (rest_hips, clip.offsets[0, 1]),
        (rest_height, np.ptp(rest[0, :, 1])),
        (hips_min, hips_y.min()),
        (hips_max, hips_y.max()),
        (travel, np.linalg.norm(clip.root_translation[-1, [0, 2]] - clip.root_translation[0, [0, 2]])),
    ]
    for expected, found in checks:
        if expected is not None:
            assert found == pytest.approx(expected, abs=0.006)
