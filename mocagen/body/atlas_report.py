"""Figures of an IUV atlas: part topology, UV range and orientation, mirror agreement,
angle distortion. ``mocagen template check`` prints them and fails on the bounds below.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mocagen.body import uv as uvlib
from mocagen.body.atlas_layout import apply_uv_flip
from mocagen.body.atlas_parts import (
    NUM_PARTS,
    PART_FLIP,
    PART_NAMES,
    mirror_corners,
    skin_faces,
)


def _chart_orientation(faces_uv: np.ndarray) -> tuple[int, int]:
    """(flipped, degenerate) triangles of one chart: sign against the chart's majority."""
    area = uvlib.signed_uv_area(faces_uv)
    sign = 1.0 if (area > 0).sum() >= (area < 0).sum() else -1.0
    return int((area * sign < 0).sum()), int((area == 0).sum())


def _part_figures(part: int, faces: np.ndarray, corner_uv: np.ndarray, distortion: np.ndarray) -> dict[str, Any]:
    """Figures of one part's skin faces (Fp, 3), their uv (Fp, 3, 2) and distortion (Fp, 3)."""
    disc = uvlib.disc_check(faces)
    flipped, degenerate = _chart_orientation(corner_uv) if len(faces) else (0, 0)
    return {
        "name": PART_NAMES[part], "faces": len(faces), "components": disc.components, "euler": disc.euler,
        "boundary_loops": disc.boundary_loops, "pinches": disc.pinches, "disc": disc.is_disc,
        "flipped": flipped, "degenerate": degenerate,
        "distortion_mean_deg": float(distortion.mean()) if len(faces) else 0.0,
        "distortion_p95_deg": float(np.percentile(distortion, 95)) if len(faces) else 0.0,
        "overlap": uvlib.uv_overlap_fraction(corner_uv),
    }  # fmt: skip


def atlas_report(
    vertices: np.ndarray, faces: np.ndarray, face_parts: np.ndarray, corner_uv: np.ndarray, vertex_flip: np.ndarray,
    uv_flip: np.ndarray,
) -> dict[str, Any]:
    """Figures of an atlas, JSON-able; ``uv_flip`` (25, 2, 3) its mirror table (the mirror
    error is how far a corner's uv is from its mirror corner's mapped through it). Topology, orientation and distortion are measured
    on the skin (largest shell); ``extra_shell_faces`` counts the faces left out.

    Keys: parts {I: {name, faces, components, euler, boundary_loops, pinches, disc,
    flipped, degenerate, distortion_mean_deg, distortion_p95_deg, overlap}}, empty_parts,
    disconnected_parts, non_disc_parts, uv_min, uv_max, flipped_triangles,
    degenerate_triangles, mirror_error, mirror_label_mismatches, faces_without_mirror,
    distortion_mean_deg, distortion_p95_deg, max_overlap, extra_shell_faces. ``overlap`` is the
    share of a chart's area covered twice (uv.uv_overlap_fraction, 256^2 samples): a chart
    can be free of flipped triangles and still wrap over itself (finger strips of a hand).
    """
    vertices = np.asarray(vertices, np.float64)
    faces = np.asarray(faces, np.int64)
    face_parts = np.asarray(face_parts).astype(np.int64)
    corner_uv = np.asarray(corner_uv, np.float64)
    skin = skin_faces(faces)
    distortion = uvlib.angle_distortion_deg(vertices, faces, corner_uv)
    parts = {
        p: _part_figures(p, faces[m], corner_uv[m], distortion[m])
        for p in range(1, NUM_PARTS + 1)
        for m in [(face_parts == p) & skin]
    }
    mirror, corner = mirror_corners(faces, vertex_flip)
    has = mirror >= 0
    want = corner_uv[has]
    got = apply_uv_flip(corner_uv[mirror[has][:, None], corner[has]], face_parts[has], np.asarray(uv_flip, np.float64))
    return {
        "parts": parts,
        "empty_parts": [p for p, r in parts.items() if r["faces"] == 0],
        "disconnected_parts": [p for p, r in parts.items() if r["components"] > 1],
        "non_disc_parts": [p for p, r in parts.items() if not r["disc"]],
        "uv_min": float(corner_uv.min()), "uv_max": float(corner_uv.max()),
        "flipped_triangles": sum(r["flipped"] for r in parts.values()),
        "degenerate_triangles": sum(r["degenerate"] for r in parts.values()),
        "mirror_error": float(np.abs(got - want).max()) if has.any() else 0.0,
        "mirror_label_mismatches": int((face_parts[mirror[has]] != PART_FLIP[face_parts[has]]).sum()),
        "faces_without_mirror": int((~has).sum()),
        "distortion_mean_deg": float(distortion[skin].mean()),
        "distortion_p95_deg": float(np.percentile(distortion[skin], 95)),
        "max_overlap": max(r["overlap"] for r in parts.values()),
        "extra_shell_faces": int((~skin).sum()),
    }  # fmt: skip


MIRROR_ERROR_BOUND = 1e-4


def atlas_failures(report: dict[str, Any]) -> list[str]:
    """The bounds ``mocagen template check`` enforces, as one line per failure (empty = pass):
    every part non-empty, connected and a disc; UV in [0, 1]; no flipped or collapsed UV
    triangle; mirror error at most MIRROR_ERROR_BOUND and mirror labels consistent."""
    out = []
    for key, what in (("empty_parts", "empty"), ("disconnected_parts", "disconnected"), ("non_disc_parts", "not a disc")):
        if report[key]:
            out.append(f"atlas: parts {report[key]} {what}")
    if report["uv_min"] < 0.0 or report["uv_max"] > 1.0:
        out.append(f"atlas: UV range [{report['uv_min']:.4f}, {report['uv_max']:.4f}] leaves [0, 1]")
    if report["flipped_triangles"] or report["degenerate_triangles"]:
        out.append(f"atlas: {report['flipped_triangles']} flipped and {report['degenerate_triangles']} collapsed UV triangles, expected 0")
    if report["mirror_error"] > MIRROR_ERROR_BOUND or report["mirror_label_mismatches"]:
        out.append(f"atlas: mirror error {report['mirror_error']:.2e} (bound {MIRROR_ERROR_BOUND:.0e}), "
                   f"{report['mirror_label_mismatches']} mirror faces with the wrong part")  # fmt: skip
    return out
