"""Which bones drive each template joint: the retarget plan of one (map, skeleton) pair.

For every mapped template joint the plan names a *primary* vector (matched exactly
every frame: the bone to the next mapped joint down its chain; for the pelvis the
right-hip -> left-hip line) and a *secondary* reference that fixes the twist about
it (the knee/elbow hinge normal for limbs, the shoulder line for the spine and head,
the torso's up line for the pelvis, the shin for the ankle). Vectors are
(from, to) pairs of template joint indices; the source side uses the mapped joints.

The collars have no primary bone (``CALIBRATED``): like a joint without a bone they
follow the source collar's rotation relative to its mapped parent, with the clip's mean
relative rotation put at the template's rest. Where a rig puts the collar and shoulder
joints is a property of the rig, not of the motion: the same CMU capture in the CMU
library's Daz rig and in cgspeed's BVH conversion has collar bones 37-40 deg apart, and
matching them would put 40-43 deg between the two files' collar and shoulder rotations
(3.6-6 deg calibrated; tests/retarget/test_same_capture.py). The shoulder's primary bone
keeps the upper arm's direction exact.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mocagen.body.skeleton import JOINT_INDEX, JOINT_NAMES, PARENTS

_MIN_BONE_M = 1e-3
_SPINE = ("spine1", "spine2", "spine3", "spine4", "spine5", "neck", "neck2", "neck3", "head", "head_top")
_UP_TARGETS = ("neck", "spine5", "neck2", "neck3", "spine4", "head", "spine3")
CALIBRATED = ("left_collar", "right_collar")  # no primary bone: see the module docstring


@dataclass
class RetargetPlan:
    """t2s: template joint -> source joint. primary/secondary: template joint -> spec.

    primary[j] = (a, b): vector from template joint a to b (source: t2s[a] -> t2s[b]).
    secondary[j] = ("vec", a, b) | ("hinge", a, b, c) where the hinge normal is
    (b - a) x (c - b) in both skeletons.
    """

    t2s: dict[int, int]
    primary: dict[int, tuple[int, int]] = field(default_factory=dict)
    secondary: dict[int, tuple] = field(default_factory=dict)  # type: ignore[type-arg]

    @property
    def bones(self) -> list[tuple[int, int]]:
        """The (from, to) template joint pairs whose directions are matched and measured."""
        return [self.primary[j] for j in sorted(self.primary)]


def _children() -> list[list[int]]:
    kids: list[list[int]] = [[] for _ in JOINT_NAMES]
    for j, p in enumerate(PARENTS):
        if p >= 0:
            kids[int(p)].append(j)
    return kids


_KIDS = _children()


def _is_source_descendant(parents: np.ndarray, child: int, ancestor: int) -> bool:
    while child >= 0:
        if child == ancestor:
            return True
        child = int(parents[child])
    return False


def _chain_target(j: int, t2s: dict[int, int], src_parents: np.ndarray, lengths) -> int | None:  # type: ignore[no-untyped-def]
    """Next mapped joint down j's first-child chain whose bone is long enough in both skeletons."""
    k = j
    while _KIDS[k]:
        k = _KIDS[k][0]
        if k in t2s and _is_source_descendant(src_parents, t2s[k], t2s[j]) and lengths(j, k) > _MIN_BONE_M:
            return k
    return None


def _first_mapped(names: tuple[str, ...], t2s: dict[int, int]) -> int | None:
    for n in names:
        if JOINT_INDEX[n] in t2s:
            return JOINT_INDEX[n]
    return None


def _pair(left: str, right: str, t2s: dict[int, int]) -> tuple[int, int] | None:
    a, b = JOINT_INDEX[right], JOINT_INDEX[left]
    return (a, b) if a in t2s and b in t2s else None


def _secondary(name: str, t2s: dict[int, int]) -> tuple | None:  # type: ignore[type-arg]
    pelvis = JOINT_INDEX["pelvis"]
    up = _first_mapped(_UP_TARGETS, t2s)
    lateral = _pair("left_shoulder", "right_shoulder", t2s) or _pair("left_collar", "right_collar", t2s) \
        or _pair("left_hip", "right_hip", t2s)  # fmt: skip
    if name == "pelvis":
        return ("vec", pelvis, up) if up is not None and pelvis in t2s else None
    if name in _SPINE:
        return ("vec", *lateral) if lateral else None
    side = name.split("_")[0]
    if name.endswith(("_hip", "_knee")):
        chain = [JOINT_INDEX[f"{side}_{n}"] for n in ("hip", "knee", "ankle")]
    elif name.endswith(("_shoulder", "_elbow", "_wrist")):
        chain = [JOINT_INDEX[f"{side}_{n}"] for n in ("shoulder", "elbow", "wrist")]
    elif name.endswith("_ankle"):
        knee = JOINT_INDEX[f"{side}_knee"]
        return ("vec", JOINT_INDEX[name], knee) if knee in t2s else None
    else:
        return None
    return ("hinge", *chain) if all(c in t2s for c in chain) else None


def make_plan(t2s: dict[int, int], src_parents: np.ndarray, rest: np.ndarray, src_pos: np.ndarray) -> RetargetPlan:
    """Build the plan from template rest joints (58, 3) and source positions (T, Js, 3)."""
    sample = src_pos[:: max(1, len(src_pos) // 32)]

    def lengths(a: int, b: int) -> float:
        lt = float(np.linalg.norm(rest[b] - rest[a]))
        ls = float(np.median(np.linalg.norm(sample[:, t2s[b]] - sample[:, t2s[a]], axis=-1)))
        return min(lt, ls)

    plan = RetargetPlan(t2s=dict(t2s))
    for j in sorted(t2s):
        name = JOINT_NAMES[j]
        if name == "pelvis":
            hips = _pair("left_hip", "right_hip", t2s)
            if hips is not None and lengths(*hips) > _MIN_BONE_M:
                plan.primary[j] = hips
        elif name not in CALIBRATED:
            k = _chain_target(j, t2s, src_parents, lengths)
            if k is not None:
                plan.primary[j] = (j, k)
        sec = _secondary(name, t2s)
        if sec is not None:
            plan.secondary[j] = sec
    return plan
