"""The retarget error table (``mocagen motions check``).

Per clip, after retargeting and posing the template from the stored float32 theta:

- bone direction angle: for every matched bone (plan.RetargetPlan.bones) and every frame, the
  angle between the source bone and the template bone; median, 95th percentile, max.
- NaN count over theta and root translation.
- foot contacts: a foot is in contact where the source foot's lowest joint is within
  1 cm (at template scale) of its lowest height in the clip; there the template foot's
  lowest point (ankle / ball joint height minus its rest height) must be within 2 cm of
  the ground. ``ground_min_cm`` is the lowest foot point over the clip (0 = no sinking).
  Both template foot joints (ankle, ball) count even where the source has no toe joint.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from mocagen.body.lbs import forward_kinematics
from mocagen.body.skeleton import JOINT_INDEX, PARENTS
from mocagen.geometry.rotations import axis_angle_to_matrix
from mocagen.retarget.transfer import Transfer

BOUNDS = {"angle_median_deg": 1.0, "angle_p95_deg": 3.0, "contact_height_max_cm": 2.0, "nan_count": 0}
_CONTACT_M = 0.01
_FEET = {"left": ("left_ankle", "left_foot"), "right": ("right_ankle", "right_foot")}


@dataclass
class CheckRow:
    """One line of the check table (angles in degrees, heights in cm)."""

    file: str
    joint_map: str
    frames: int
    bones: int
    angle_median_deg: float
    angle_p95_deg: float
    angle_max_deg: float
    contact_frames: int
    contact_height_max_cm: float
    ground_min_cm: float
    nan_count: int
    ok: bool

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


def _posed_joints(tr: Transfer) -> np.ndarray:
    clip = tr.clip
    rot = axis_angle_to_matrix(clip.theta.astype(np.float64))
    world = forward_kinematics(rot, tr.rest_joints, PARENTS, clip.root_translation.astype(np.float64))
    return world[..., :3, 3]


def bone_angles(tr: Transfer, posed: np.ndarray) -> np.ndarray:
    """(T, B) angles in degrees between source and template bone directions."""
    if not tr.plan.bones:
        return np.zeros((posed.shape[0], 0))
    a = np.array([b[0] for b in tr.plan.bones])
    b = np.array([b[1] for b in tr.plan.bones])
    d_t = posed[:, b] - posed[:, a]
    d_s = tr.source_dirs
    cos = np.sum(d_t * d_s, -1) / np.maximum(np.linalg.norm(d_t, axis=-1) * np.linalg.norm(d_s, axis=-1), 1e-12)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def foot_contacts(tr: Transfer, posed: np.ndarray) -> tuple[int, float, float]:
    """(contact frame count over both feet, max |height| at contacts cm, lowest foot point cm)."""
    count, worst, lowest = 0, 0.0, np.inf
    for joints in _FEET.values():
        names = [n for n in joints if n in tr.source_foot_height]
        if not names:
            continue
        ids = [JOINT_INDEX[n] for n in joints]  # both template joints, mapped or not (a toe-less source)
        h_tpl = np.min(posed[:, ids, 1] - tr.rest_joints[ids, 1], axis=1)
        h_src = np.min(np.stack([tr.source_foot_height[n] for n in names]), axis=0) * tr.scale
        contact = h_src < _CONTACT_M
        lowest = min(lowest, float(h_tpl.min()))
        if contact.any():
            count += int(contact.sum())
            worst = max(worst, float(np.abs(h_tpl[contact]).max()))
    return count, 100.0 * worst, 100.0 * (0.0 if not np.isfinite(lowest) else lowest)


def check_transfer(tr: Transfer) -> CheckRow:
    """The table row of one retargeted clip; ``ok`` is False when a BOUNDS entry is missed."""
    clip = tr.clip
    nan_count = int((~np.isfinite(clip.theta)).sum() + (~np.isfinite(clip.root_translation)).sum())
    posed = _posed_joints(tr)
    ang = bone_angles(tr, posed)
    flat = ang[np.isfinite(ang)]
    med = float(np.median(flat)) if flat.size else 0.0
    p95 = float(np.percentile(flat, 95)) if flat.size else 0.0
    mx = float(flat.max()) if flat.size else 0.0
    contacts, height, ground = foot_contacts(tr, posed)
    ok = (med < BOUNDS["angle_median_deg"] and p95 < BOUNDS["angle_p95_deg"]
          and height <= BOUNDS["contact_height_max_cm"] and nan_count == 0 and flat.size > 0)  # fmt: skip
    return CheckRow(
        file=clip.source_path, joint_map=clip.joint_map, frames=clip.num_frames, bones=len(tr.plan.bones),
        angle_median_deg=med, angle_p95_deg=p95, angle_max_deg=mx, contact_frames=contacts,
        contact_height_max_cm=height, ground_min_cm=ground, nan_count=nan_count, ok=bool(ok),
    )  # fmt: skip
