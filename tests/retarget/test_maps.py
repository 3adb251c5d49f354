"""Joint maps: detection, YAML maps and their errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from mocagen.body.skeleton import JOINT_INDEX
from mocagen.errors import InputFileError
from mocagen.retarget.maps import (
    BUILTIN_MAPS,
    CORE_JOINTS,
    detect_map,
    get_map,
    load_map,
    normalize_name,
)

MIXAMO = ["mixamorig5:Hips", "mixamorig5:Spine", "mixamorig5:Spine1", "mixamorig5:Spine2", "mixamorig5:Neck",
          "mixamorig5:Head"] + [f"mixamorig5:{s}{n}" for s in ("Left", "Right")
                                for n in ("Shoulder", "Arm", "ForeArm", "Hand", "UpLeg", "Leg", "Foot", "ToeBase")]  # fmt: skip


def test_prefixes_and_case_are_ignored() -> None:
    assert normalize_name("mixamorig5:LeftArm") == normalize_name("mixamorig_LeftArm") == "leftarm"
    assert detect_map(MIXAMO).name == "mixamo"
    assert detect_map([n.replace("mixamorig5:", "mixamorig:").upper() for n in MIXAMO]).name == "mixamo"


def test_every_builtin_map_detects_itself() -> None:
    for name, jmap in BUILTIN_MAPS.items():
        assert detect_map(list(jmap.joints.values())).name == name
        assert all(JOINT_INDEX[j] in jmap.resolve(list(jmap.joints.values())) for j in CORE_JOINTS)


def test_unknown_skeleton_error() -> None:
    with pytest.raises(InputFileError) as err:
        detect_map(["base", "child1", "child2"], "walk.bvh")
    msg = str(err.value)
    assert msg.startswith("walk.bvh:skeleton:") and "base, child1, child2" in msg and "--map" in msg


def test_yaml_map(tmp_path: Path) -> None:
    path = tmp_path / "rig.yaml"
    joints = {k: f"X_{v}" for k, v in BUILTIN_MAPS["bandai"].joints.items()}
    path.write_text("name: rig\njoints:\n" + "".join(f"  {k}: {v}\n" for k, v in joints.items()))
    jmap = load_map(path)
    assert jmap.name == "rig" and jmap.joints == joints
    assert get_map(str(path), []).digest == jmap.digest != BUILTIN_MAPS["bandai"].digest
    assert len(jmap.resolve(list(joints.values()))) == len(joints)


@pytest.mark.parametrize(("text", "where"), [
    ("joints: [1, 2]\n", "joints"),
    ("joints:\n  left_thigh: Foo\n", "joints.left_thigh"),
    ("joints:\n  pelvis: 3\n", "joints.pelvis"),
    ("joints: {pelvis: Hips}\nextra: 1\n", "extra"),
    ("joints: {pelvis: [\n", None),
    ("joints: {pelvis: Hips}\nname: [1]\n", "name"),
    # an alias bomb: 9 levels of 9 references, 387 million strings when printed
    ("joints: {pelvis: Hips}\ndescription:\n  - &a [x, x, x, x, x, x, x, x, x]\n"
     + "".join(f"  - &{c} [{', '.join(['*' + p] * 9)}]\n" for p, c in zip("abcdefgh", "bcdefghi", strict=True)), "description"),
    ("joints: " + "[" * 5000 + "]" * 5000 + "\n", None),
    ("bomb:\n  - &a [x, x, x, x, x, x, x, x, x]\n"
     + "".join(f"  - &{c} [{', '.join(['*' + p] * 9)}]\n" for p, c in zip("abcdefgh", "bcdefghi", strict=True))
     + "joints: {pelvis: *i}\n", "bomb"),  # an unknown key is refused before any value is printed
    ("joints:\n  pelvis:\n    - &a [x, x, x, x, x, x, x, x, x]\n"
     + "".join(f"    - &{c} [{', '.join(['*' + p] * 9)}]\n" for p, c in zip("abcdefgh", "bcdefghi", strict=True)),
     "joints.pelvis"),
])  # fmt: skip
def test_yaml_map_errors_name_file_and_key(tmp_path: Path, text: str, where: str | None) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(InputFileError) as err:
        load_map(path)
    assert str(err.value).startswith(f"{path}:{where}:" if where else f"{path}:")


def test_package_exports_the_public_api() -> None:
    import mocagen.retarget as retarget

    for name in ("retarget_clip", "retarget_file", "transfer", "load_clip", "save_clip", "detect_map", "load_map"):
        assert callable(getattr(retarget, name))
