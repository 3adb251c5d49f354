"""Joint maps: which source joint drives which template joint.

A map is a table ``template joint name -> source joint name`` (names compared
after stripping namespaces such as ``mixamorig5:`` and ignoring case). Built-in
maps cover Mixamo, CMU (cgspeed MotionBuilder-friendly and 3dsMax-friendly BVH, the
Daz/Poser-style FBX conversion),
Bandai-Namco, generic BVH names (Boxing/bvhio style) and MakeHuman/anny bone
names; ``detect_map`` picks the one that matches a skeleton best. A user map is a
YAML file (docs/retarget.md, "Joint maps")::

    name: my_rig            # optional, defaults to the file stem
    joints:                 # template joint: source joint
      pelvis: Hips
      left_hip: L_Thigh
      ...

Template joints left out stay at rest (coverage False).
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from mocagen.body.skeleton import JOINT_INDEX, JOINT_NAMES
from mocagen.errors import InputFileError

# Template joints a map must drive to be usable (torso and limbs down to wrists/ankles).
CORE_JOINTS = (
    "pelvis", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
)  # fmt: skip
_MAX_MAP_BYTES = 1 << 20


def normalize_name(name: str) -> str:
    """``mixamorig5:LeftArm`` -> ``leftarm``: namespace/prefix dropped, lower case."""
    from mocagen.motion.registry import strip_prefix

    return strip_prefix(str(name)).strip().lower()


@dataclass(frozen=True)
class JointMap:
    """template joint name -> source joint name (as written in the file)."""

    name: str
    joints: dict[str, str]
    description: str = ""
    origin: str = "built-in"
    meta: dict[str, str] = field(default_factory=dict)

    @property
    def digest(self) -> str:
        """sha256 (16 hex) of the table, part of the clip cache key."""
        blob = json.dumps({"name": self.name, "joints": self.joints}, sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def resolve(self, source_names: list[str]) -> dict[int, int]:
        """template joint index -> source joint index, for joints present in the source."""
        lookup: dict[str, int] = {}
        for i, n in enumerate(source_names):
            lookup.setdefault(normalize_name(n), i)
        out: dict[int, int] = {}
        for tname, sname in self.joints.items():
            idx = lookup.get(normalize_name(sname))
            if idx is not None:
                out[JOINT_INDEX[tname]] = idx
        return out


def _sided(table: dict[str, str], left: str, right: str) -> dict[str, str]:
    """Expand ``{"hip": "{S}UpLeg"}`` into left_/right_ entries ({S} -> left / right token)."""
    out = {}
    for key, pattern in table.items():
        out[f"left_{key}"] = pattern.replace("{S}", left)
        out[f"right_{key}"] = pattern.replace("{S}", right)
    return out


def _mixamo() -> dict[str, str]:
    joints = {"pelvis": "Hips", "spine1": "Spine", "spine3": "Spine1", "spine5": "Spine2",
              "neck": "Neck", "head": "Head", "head_top": "HeadTop_End"}  # fmt: skip
    side = {"hip": "{S}UpLeg", "knee": "{S}Leg", "ankle": "{S}Foot", "foot": "{S}ToeBase",
            "collar": "{S}Shoulder", "shoulder": "{S}Arm", "elbow": "{S}ForeArm", "wrist": "{S}Hand",
            "hand": "{S}HandMiddle1", "middle2": "{S}HandMiddle2", "middle3": "{S}HandMiddle3"}  # fmt: skip
    for finger in ("thumb", "index", "ring", "pinky"):
        for k in (1, 2, 3):
            side[f"{finger}{k}"] = "{S}Hand" + finger.capitalize() + str(k)
    joints.update(_sided(side, "Left", "Right"))
    return joints


def _cmu_mb() -> dict[str, str]:
    # CMU's Neck and LeftFingerBase sit on their parents (zero offsets); the next joints carry the bones.
    # Neck is the lower neck (the neck's base, as Mixamo's and Daz's Neck), Neck1 the upper neck,
    # halfway to the head.
    joints = {"pelvis": "Hips", "spine1": "LowerBack", "spine3": "Spine", "spine5": "Spine1",
              "neck": "Neck", "neck3": "Neck1", "head": "Head"}  # fmt: skip
    joints.update(_sided({"hip": "{S}UpLeg", "knee": "{S}Leg", "ankle": "{S}Foot", "foot": "{S}ToeBase",
                          "collar": "{S}Shoulder", "shoulder": "{S}Arm", "elbow": "{S}ForeArm",
                          "wrist": "{S}Hand"}, "Left", "Right"))  # fmt: skip
    joints.update({"left_hand": "LFingers", "right_hand": "RFingers", "left_thumb1": "LThumb", "right_thumb1": "RThumb"})
    return joints


def _cmu_max() -> dict[str, str]:
    # lowerneck is the neck's base, Neck the upper neck (halfway to the head), as in cmu_mb
    joints = {"pelvis": "Hips", "spine1": "lowerback", "spine3": "Chest", "spine5": "Chest2",
              "neck": "lowerneck", "neck3": "Neck", "head": "Head"}  # fmt: skip
    joints.update(_sided({"hip": "{S}Hip", "knee": "{S}Knee", "ankle": "{S}Ankle", "foot": "{S}Toe",
                          "collar": "{S}Collar", "shoulder": "{S}Shoulder", "elbow": "{S}Elbow",
                          "wrist": "{S}Wrist"}, "Left", "Right"))  # fmt: skip
    joints.update({"left_hand": "LFingers", "right_hand": "RFingers", "left_thumb1": "LThumb", "right_thumb1": "RThumb"})
    return joints


def _cmu_daz() -> dict[str, str]:
    """Daz/Poser-style names of the CMU library's FBX conversion ("Huge FBX Mocap Library").

    The clip-named node above ``hip`` (``01_01``) is the source root and stays unmapped;
    ``l/rButtock`` sit between ``hip`` and ``l/rThigh`` (the hip joint). Fingers have two
    bones each and are not animated: they keep their rest curl relative to the hand."""
    joints = {"pelvis": "hip", "spine1": "abdomen", "spine5": "chest", "neck": "neck", "head": "head"}
    side = {"hip": "{S}Thigh", "knee": "{S}Shin", "ankle": "{S}Foot", "collar": "{S}Collar",
            "shoulder": "{S}Shldr", "elbow": "{S}ForeArm", "wrist": "{S}Hand", "hand": "{S}Mid1",
            "middle2": "{S}Mid2"}  # fmt: skip
    for finger, name in (("thumb", "Thumb"), ("index", "Index"), ("ring", "Ring"), ("pinky", "Pinky")):
        for k in (1, 2):
            side[f"{finger}{k}"] = "{S}" + name + str(k)
    joints.update(_sided(side, "l", "r"))
    return joints


def _bandai() -> dict[str, str]:
    joints = {"pelvis": "Hips", "spine1": "Spine", "spine5": "Chest", "neck": "Neck", "head": "Head"}
    joints.update(_sided({"hip": "UpperLeg_{S}", "knee": "LowerLeg_{S}", "ankle": "Foot_{S}", "foot": "Toes_{S}",
                          "collar": "Shoulder_{S}", "shoulder": "UpperArm_{S}", "elbow": "LowerArm_{S}",
                          "wrist": "Hand_{S}"}, "L", "R"))  # fmt: skip
    return joints


def _generic_boxing() -> dict[str, str]:
    joints = {"pelvis": "Hips", "spine1": "Ab", "spine5": "Chest", "neck": "Neck", "head": "Head"}
    joints.update(_sided({"hip": "{S}Hip", "knee": "{S}Knee", "ankle": "{S}Ankle", "foot": "{S}Toes",
                          "collar": "{S}Collar", "shoulder": "{S}Shoulder", "elbow": "{S}Elbow",
                          "wrist": "{S}Wrist"}, "Left", "Right"))  # fmt: skip
    return joints


def _generic_uparm() -> dict[str, str]:
    joints = {"pelvis": "Hips", "spine5": "Chest", "neck": "Neck", "head": "Head"}
    joints.update(_sided({"hip": "{S}UpLeg", "knee": "{S}LowLeg", "ankle": "{S}Foot",
                          "collar": "{S}Collar", "shoulder": "{S}UpArm", "elbow": "{S}LowArm",
                          "wrist": "{S}Hand"}, "Left", "Right"))  # fmt: skip
    return joints


def _makehuman() -> dict[str, str]:
    """MakeHuman 'default' rig = anny's bone labels (as in the template derivation)."""
    joints = {"pelvis": "root", "spine1": "spine05", "spine2": "spine04", "spine3": "spine03", "spine4": "spine02",
              "spine5": "spine01", "neck": "neck01", "neck2": "neck02", "neck3": "neck03", "head": "head"}  # fmt: skip
    side = {"hip": "upperleg01.{S}", "knee": "lowerleg01.{S}", "ankle": "foot.{S}", "foot": "toe3-1.{S}",
            "collar": "clavicle.{S}", "shoulder": "upperarm01.{S}", "elbow": "lowerarm01.{S}", "wrist": "wrist.{S}",
            "hand": "finger3-1.{S}", "middle2": "finger3-2.{S}", "middle3": "finger3-3.{S}"}  # fmt: skip
    for finger, k in (("thumb", 1), ("index", 2), ("ring", 4), ("pinky", 5)):
        for i in (1, 2, 3):
            side[f"{finger}{i}"] = f"finger{k}-{i}.{{S}}"
    joints.update(_sided(side, "L", "R"))
    return joints


BUILTIN_MAPS: dict[str, JointMap] = {
    m.name: m
    for m in (
        JointMap("mixamo", _mixamo(), "Adobe Mixamo (mixamorig*: prefixes)"),
        JointMap("cmu_mb", _cmu_mb(), "CMU mocap, cgspeed MotionBuilder-friendly BVH (LeftUpLeg, LowerBack, ...)"),
        JointMap("cmu_max", _cmu_max(), "CMU mocap, cgspeed 3dsMax-friendly BVH (LeftHip, lowerback, Chest2, ...)"),
        JointMap("cmu_daz", _cmu_daz(), "CMU mocap, Daz/Poser-style FBX (hip, abdomen, chest, lShldr, rThigh, ...)"),
        JointMap("bandai", _bandai(), "Bandai-Namco Research Motiondataset (UpperLeg_L, ...)"),
        JointMap("generic_bvh", _generic_boxing(), "generic BVH (Hips, Ab, Chest, LeftCollar, LeftHip, LeftToes)"),
        JointMap("generic_uparm", _generic_uparm(), "generic BVH (LeftUpArm, LeftLowArm, LeftUpLeg, LeftLowLeg)"),
        JointMap("makehuman", _makehuman(), "MakeHuman / anny default rig (upperleg01.L, spine05, ...)"),
    )
}
for _m in BUILTIN_MAPS.values():  # import-time invariant: every key is a template joint
    assert all(k in JOINT_INDEX for k in _m.joints), _m.name


def _score(jmap: JointMap, source_names: list[str]) -> tuple[int, int, float]:
    hit = jmap.resolve(source_names)
    core = sum(JOINT_INDEX[n] in hit for n in CORE_JOINTS)
    return core, len(hit), len(hit) / max(1, len(jmap.joints))


def detect_map(source_names: list[str], path: str | os.PathLike[str] = "<clip>") -> JointMap:
    """The built-in map that covers every core joint and the most joints (then the largest
    share of its own table).

    Raises InputFileError naming the file, the joint names found and how to give a map.
    """
    best: tuple[tuple[int, int, float], JointMap] | None = None
    for jmap in BUILTIN_MAPS.values():
        score = _score(jmap, source_names)
        if score[0] == len(CORE_JOINTS) and (best is None or score > best[0]):
            best = (score, jmap)
    if best is None:
        shown = ", ".join(source_names[:40]) + (" ..." if len(source_names) > 40 else "")
        raise InputFileError(
            path, "skeleton", f"joint names of a known skeleton ({', '.join(BUILTIN_MAPS)})",
            f"{len(source_names)} joints: {shown}",
            "write a YAML joint map ('joints: {pelvis: Hips, left_hip: ..., ...}', see docs/retarget.md, 'Joint maps') "
            "and pass it with --map FILE (CLI) or sources.joint_map (recipe)",
        )  # fmt: skip
    return best[1]


def load_map(path: str | os.PathLike[str]) -> JointMap:
    """Read a YAML joint map (see module docstring); errors name the file and key."""
    import yaml

    p = Path(path)
    try:
        if p.stat().st_size > _MAX_MAP_BYTES:
            raise InputFileError(p, None, f"a joint map under {_MAX_MAP_BYTES} bytes", f"{p.stat().st_size} bytes")
        data = yaml.safe_load(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputFileError(p, None, "a readable YAML joint map", exc.strerror or str(exc)) from None
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise InputFileError(p, None, "valid YAML", str(exc).splitlines()[0]) from None
    except RecursionError:
        raise InputFileError(p, None, "a joint map of plain keys and names", "lists or mappings nested too deeply") from None
    if not isinstance(data, dict) or not isinstance(data.get("joints"), dict):
        raise InputFileError(p, "joints", "a mapping 'joints: {template_joint: source_joint}'", type(data).__name__)
    unknown = sorted(set(data) - {"name", "joints", "description"})
    if unknown:
        raise InputFileError(p, unknown[0], "keys name, joints, description", f"unknown key {unknown[0]!r}")
    for key in ("name", "description"):  # text, never a structure (a YAML alias bomb prints forever)
        if data.get(key) is not None and not isinstance(data[key], str):
            raise InputFileError(p, key, "text", type(data[key]).__name__)
    joints: dict[str, str] = {}
    for key, value in data["joints"].items():
        if key not in JOINT_INDEX:
            close = [n for n in JOINT_NAMES if str(key).lower().replace("l_", "left_") in n][:3]
            raise InputFileError(p, f"joints.{key}", "a template joint name (docs/template.md, 'The 58 joints')",
                                 repr(key), f"did you mean {close}?" if close else None)  # fmt: skip
        if not isinstance(value, str) or not value:
            found = type(value).__name__ if isinstance(value, (list, dict)) else repr(value)  # a list may be a bomb
            raise InputFileError(p, f"joints.{key}", "a source joint name (string)", found)
        joints[str(key)] = value
    name = str(data.get("name") or p.stem)
    return JointMap(name, joints, str(data.get("description", "")), origin=str(p))


def get_map(spec: str | os.PathLike[str] | JointMap | None, source_names: list[str], path: str = "<clip>") -> JointMap:
    """Resolve ``spec``: None -> detect, a built-in name, or a YAML file path."""
    if isinstance(spec, JointMap):
        return spec
    if spec is None:
        return detect_map(source_names, path)
    if str(spec) in BUILTIN_MAPS:
        return BUILTIN_MAPS[str(spec)]
    if Path(spec).suffix.lower() in (".yaml", ".yml") or Path(spec).exists():
        return load_map(spec)
    raise InputFileError(spec, None, f"a built-in map ({', '.join(BUILTIN_MAPS)}) or a YAML file", "neither")
