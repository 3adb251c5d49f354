"""Ground-truth consistency checks on sampled frames of a dataset (used by validate).

Tolerances: camera algebra 1e-4 m and 0.01 px (float32 storage); FK 1 mm;
weak-perspective residual re-derived within 0.05 px; the render checks use the
thresholds of ``mocagen.render.groundtruth``.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

import numpy as np

from mocagen.qa.findings import Finding

PELVIS = 1


class _Tally:
    def __init__(self) -> None:
        self.frames: dict[str, int] = defaultdict(int)
        self.failed: dict[str, list[str]] = defaultdict(list)
        self.worst: dict[str, float] = defaultdict(float)
        self.units: dict[str, str] = {}

    def add(self, name: str, ok: bool, value: float, unit: str, where: str) -> None:
        self.frames[name] += 1
        self.units[name] = unit
        self.worst[name] = max(self.worst[name], float(value))
        if not ok:
            self.failed[name].append(where)

    def findings(self) -> list[Finding]:
        out = []
        for name in self.frames:
            bad = self.failed[name]
            detail = f"{self.frames[name] - len(bad)}/{self.frames[name]} frames pass, worst {self.worst[name]:.4g} {self.units[name]}"
            if bad:
                detail += f"; failing: {', '.join(bad[:4])}"
            out.append(Finding(f"gt.{name}", not bad, detail))
        return out


def _camera_checks(fr: dict[str, np.ndarray], tally: _Tally, where: str) -> None:
    R, t, K = fr["R"].astype(np.float64), fr["t"].astype(np.float64), fr["K"].astype(np.float64)
    ortho = float(np.abs(R @ R.T - np.eye(3)).max())
    tally.add("rotation_orthonormal", ortho < 1e-5 and np.linalg.det(R) > 0, ortho, "", where)
    jw, jc = fr["joints3d_world"].astype(np.float64), fr["joints3d_cam"].astype(np.float64)
    err = float(np.abs(jw @ R.T + t - jc).max())
    tally.add("joints3d_cam", err < 1e-4, err, "m", where)
    proj = jc @ K.T
    px = float(np.abs(proj[:, :2] / proj[:, 2:] - fr["joints2d"]).max())
    tally.add("joints2d_projection", px < 0.01, px, "px", where)
    size = fr["iuv"].shape[1]
    X = (jw - jw[PELVIS]) @ R.T
    s, tx, ty = fr["weak_persp"].astype(np.float64)
    wp = (s * X[:, :2] + [tx, ty] + 1.0) * size / 2.0
    rms = float(np.sqrt(np.mean(np.sum((wp - fr["joints2d"]) ** 2, axis=1))))
    tally.add("weak_perspective", abs(rms - float(fr["weak_persp_residual"])) < 0.05, rms, "px rms", where)


def _iuv_checks(fr: dict[str, np.ndarray], tally: _Tally, where: str) -> None:
    iuv = fr["iuv"]
    bg = iuv[..., 0] == 0
    ok = int(iuv[..., 0].max()) <= 24 and not iuv[bg][:, 1:].any() and (~bg).any()
    tally.add("iuv_values", ok, float((~bg).mean()), "foreground fraction", where)


def _pixel_checks(fr: dict[str, np.ndarray], template: Any, vertices: np.ndarray, part_sets: Any,
                  tally: _Tally, where: str) -> None:
    from mocagen.render import groundtruth as g
    from mocagen.render.frames import joints_visible, part_table

    vis = fr["joints_vis"].astype(bool)
    r = g.check_joints_on_parts(fr["iuv"], fr["joints2d"], vis, part_sets)
    tally.add("joints_on_parts", r.passed, r.worst, "fraction off", where)
    if "face_id" in fr:
        r = g.check_surface_reprojection(fr["face_id"], fr["barycentric"].astype(np.float32), vertices, template.faces,
                                         fr["K"], fr["R"], fr["t"], max_px=0.6)
        tally.add("surface_reprojection", r.passed, r.worst, "px", where)
    if "depth" in fr:
        depth = fr["depth"].astype(np.float32) / 1000.0
        tol = g.joint_depth_tolerance(template.shaped_vertices(fr["shape"]), template.rest_joints(fr["shape"]))
        args = (fr["joints2d"], fr["joints3d_cam"][:, 2], depth)
        index, allowed = fr["iuv"][..., 0], part_table(template)
        # The flags were decided on float depth, the check sees depth rounded to mm: a joint
        # whose depth gap lies within VISIBILITY_BAND_M of its tolerance may go either way;
        # every other joint must carry exactly the flag the stored depth gives it.
        surely = joints_visible(*args, tol - VISIBILITY_BAND_M, index, allowed)
        maybe = joints_visible(*args, tol + VISIBILITY_BAND_M, index, allowed)
        wrong = int(((surely & ~vis) | (vis & ~maybe)).sum())
        tally.add("visibility", wrong == 0, wrong, f"joints differ outside the +-{VISIBILITY_BAND_M * 1000:.0f} mm band", where)


# Half-width of the band around a joint's depth tolerance where validate accepts either
# visibility flag: depth is stored in whole millimetres (0.5 mm rounding) and joints in
# float32; 2 mm covers both with room, and still flags any joint decided against depth.
VISIBILITY_BAND_M = 0.002


GROUND_TOLERANCE_M = 0.01


def _spread(n: int, k: int) -> list[int]:
    """Up to ``k`` of the indices 0..n-1, evenly spread, first and last included."""
    return [int(i) for i in np.unique(np.linspace(0, n - 1, min(k, n)).round().astype(int))]


def check_grounding(dataset: Any, template: Any, clips: int) -> Finding:
    """The lowest sole vertex of ``clips`` whole clips (spread evenly over the splits),
    re-posed from their stored pose, shape and root translation, is within
    GROUND_TOLERANCE_M of y = 0 at every contact frame (body.ground.contact_frames)."""
    from mocagen.body.ground import contact_frames, sole_points, sole_vertices
    from mocagen.body.lbs import ShapedBody
    from mocagen.motion.clip import CLIP_FPS

    soles = sole_vertices(template)
    worst, checked, contacts, bad = 0.0, 0, 0, []
    per_split = max(1, clips // max(1, len(dataset.splits)))
    for split in dataset.splits:
        sp = dataset[split]
        all_clips = sp.clips()
        for k in _spread(len(all_clips), per_split):
            c = all_clips[k]
            fr = sp.read_clip(c, ("pose", "shape", "root_translation", "frame_index"))
            step = float(np.median(np.diff(fr["frame_index"]))) if c.num_frames > 1 else 1.0
            p = sole_points(ShapedBody(template, fr["shape"][0]), soles, fr["pose"], fr["root_translation"])
            on = contact_frames(p, CLIP_FPS / max(step, 1.0))
            err = float(np.abs(p[on, 1]).max()) if on.any() else 0.0
            checked, contacts, worst = checked + 1, contacts + int(on.sum()), max(worst, err)
            if err > GROUND_TOLERANCE_M:
                bad.append(f"{c.sequence_id} x {c.identity_id} ({err * 100:.1f} cm)")
    detail = (f"{checked - len(bad)}/{checked} clips keep every contact within {GROUND_TOLERANCE_M * 100:.0f} cm "
              f"of the floor ({contacts} contact frames), worst {worst * 100:.2f} cm")
    return Finding("gt.grounding", not bad, detail + (f"; failing: {', '.join(bad[:4])}" if bad else ""))


def check_ground_truth(dataset: Any, template: Any, sample: int, pixels: bool = True) -> list[Finding]:
    """Checks on ``sample`` frames spread evenly over the splits."""
    from mocagen.body.lbs import pose_body

    tally = _Tally()
    part_sets = None
    notes: list[Finding] = []
    if template is None:
        notes.append(Finding("gt.template", True, "template with the dataset's hash not found: FK and pixel checks skipped", skipped=True))
    elif pixels:
        from mocagen.render.groundtruth import joint_part_sets

        part_sets = joint_part_sets(template.skin_indices, template.skin_weights, template.faces, template.face_parts, template.parents)
    if not pixels:
        notes.append(Finding("gt.pixels", True, "stub-engine build: pixel checks skipped", skipped=True))
    per_split = max(1, sample // max(1, len(dataset.splits)))
    for split in dataset.splits:
        sp = dataset[split]
        for idx in _spread(len(sp), per_split):
            fr = sp.read(int(idx))
            where = f"{split}[{idx}]"
            _camera_checks(fr, tally, where)
            if pixels:
                _iuv_checks(fr, tally, where)
            if template is None:
                continue
            body = pose_body(template, fr["pose"][None], fr["shape"], fr["root_translation"][None])
            err = float(np.abs(body.joints[0] - fr["joints3d_world"]).max())
            tally.add("forward_kinematics", err < 1e-3, err * 1000, "mm", where)
            if part_sets is not None:
                _pixel_checks(fr, template, body.vertices[0], part_sets, tally, where)
    if template is not None:
        notes.append(check_grounding(dataset, template, max(2, sample // 3)))
    return notes + tally.findings()
