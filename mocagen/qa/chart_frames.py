"""Built frames for chart checks: the template rendered in a few poses from a ring of
cameras (GL), measured with ``chart_stats`` and set beside DensePose's reference.

``built_chart_summary(template)`` -> {part: summary row}; ``chart_check(template)``
-> (rows, failure lines).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mocagen.qa import chart_stats

AZIMUTHS_DEG = (0, 25, -25, 60, -60, 180, 155, -155, 120, -120)
IMAGE_PX = 320


def chart_poses(template: Any) -> np.ndarray:
    """(3, 58, 3) axis-angle poses: rest (A-pose), arms raised forward and bent, a stride."""
    from mocagen.body.skeleton import JOINT_INDEX

    theta = np.zeros((3, len(template.parents), 3))
    j = JOINT_INDEX
    for side, s in (("left", 1.0), ("right", -1.0)):
        theta[1, j[f"{side}_shoulder"]] = [-0.6, 0.0, 0.0]
        theta[1, j[f"{side}_elbow"]] = [0.0, -0.6 * s, 0.0]
        theta[2, j[f"{side}_hip"]] = [0.35 * s, 0.0, 0.0]
        theta[2, j[f"{side}_knee"]] = [0.5 if s < 0 else 0.1, 0.0, 0.0]
    return theta


def render_chart_frames(template: Any, size: int = IMAGE_PX) -> list[np.ndarray]:
    """IUV frames (H, W, 3) uint8 of the mean body in chart_poses from AZIMUTHS_DEG."""
    from mocagen.body.lbs import pose_body
    from mocagen.errors import RenderError
    from mocagen.geometry.projection import frame_camera, make_camera
    from mocagen.render.iuv import IUVRenderer

    posed = pose_body(template, chart_poses(template))
    frames = []
    with IUVRenderer(template, size, size, channels=("iuv",)) as renderer:
        for k in range(len(posed.vertices)):
            for az in AZIMUTHS_DEG:
                cam = make_camera(az, 5.0, 4.0, 40.0, out_size=size, person_px=0.9 * size)
                fc = frame_camera(cam, posed.joints[k], posed.vertices[k], out_size=size, person_px=0.9 * size)
                iuv = renderer.render_frame(posed.vertices[k], fc).iuv
                if iuv is None:
                    raise RenderError("chart frames: the renderer returned no iuv channel")
                frames.append(iuv.copy())
    return frames


def built_chart_summary(template: Any) -> dict[int, dict[str, Any]]:
    """chart_stats.summarize over render_chart_frames (each frame one person)."""
    stats = []
    for iuv in render_chart_frames(template):
        stats.extend(chart_stats.image_stats(iuv))
    return chart_stats.summarize(stats)


def chart_check(template: Any) -> tuple[dict[str, dict[int, dict[str, Any]]], list[str]]:
    """Built frames against the committed reference (chart_stats.consensus):
    ({"real", "synth", "built"}: rows, failure lines)."""
    built = built_chart_summary(template)
    ref = chart_stats.load_reference()
    return {**ref, "built": built}, chart_stats.compare_to_reference(built, chart_stats.consensus(ref))
