"""Dense correspondences for real images (DenseRaC's offline step for DensePose output).

A k-D tree holds the template's (I, U, V) points (its atlas, which must be of version 2,
DensePose's chart layout): every face corner gives its vertex the
face's part I and the corner's (U, V) (a vertex on a chart seam appears once per distinct
chart point). Each visible pixel of a DensePose IUV image is matched to its nearest
template point of the same part, within ``tau`` in (U, V) units; samples with fewer than
``min_pairs`` pairs are rejected. When the image holds several people (connected
foreground components), the one with the largest saliency ``s = |m| / ||m_c - I_c||``
(mask area over the distance of its centroid to the image centre) is kept.

numpy + scipy + OpenCV only (no torch), so it lives beside the trainer that uses it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from mocagen.body.template import Template
from mocagen.errors import TemplateError
from mocagen.files import atomic_path

PART_SPACING = 10.0  # I scaled so that points of different parts are never within tau
MIN_PAIRS = 200
TAU_RANGE = (0.01, 0.1)


@dataclass
class MatchResult:
    """Correspondences of one image.

    Attributes:
        pixels: (N, 2) int32 (x, y); vertices: (N,) int64 template vertex ids; distances: (N,)
        float32 in (U, V) units; people: connected foreground components found;
        saliency: (people,) s of each; kept: index of the person kept; accepted: N >= min_pairs.
    """

    pixels: np.ndarray
    vertices: np.ndarray
    distances: np.ndarray
    people: int
    saliency: np.ndarray
    kept: int
    accepted: bool


def template_iuv_points(template: Template) -> tuple[np.ndarray, np.ndarray]:
    """(P, 3) distinct (I, U, V) points of the template's face corners and (P,) their vertex ids."""
    faces = np.asarray(template.faces, dtype=np.int64)
    part = np.repeat(np.asarray(template.face_parts, np.float64), 3)
    uv = np.asarray(template.corner_uv, np.float64).reshape(-1, 2)
    pts = np.column_stack([part, uv])
    verts = faces.reshape(-1)
    key = np.column_stack([pts, verts])
    _, first = np.unique(np.round(key, 6), axis=0, return_index=True)
    return pts[first], verts[first]


class Matcher:
    """k-D tree over the template's (I, U, V); ``match(iuv)`` per image."""

    def __init__(self, template: Template, tau: float = 0.05, min_pairs: int = MIN_PAIRS) -> None:
        from scipy.spatial import cKDTree

        if not TAU_RANGE[0] <= tau <= TAU_RANGE[1]:
            raise ValueError(f"tau: expected {TAU_RANGE[0]}..{TAU_RANGE[1]}, found {tau}")
        if template.atlas_version < 2:
            raise TemplateError(f"template {template.content_hash[:12]}: atlas version {template.atlas_version}, "
                                "expected 2 (DensePose's chart layout, which DensePose output follows); "
                                "run 'mocagen template rechart'")
        pts, self.point_vertex = template_iuv_points(template)
        self.tree = cKDTree(pts * [PART_SPACING, 1.0, 1.0])
        self.tau, self.min_pairs = tau, min_pairs

    def match(self, iuv: np.ndarray) -> MatchResult:
        """iuv: (H, W, 3) uint8, channel 0 = I, 1 = U*255, 2 = V*255 (DensePose PNG as cv2 reads it)."""
        labels = iuv[..., 0].astype(np.int64)
        fg = (labels > 0) & (labels <= 24)
        count, comp, stats, centroids = cv2.connectedComponentsWithStats(fg.astype(np.uint8), connectivity=8)
        H, W = labels.shape
        centre = np.array([(W - 1) / 2.0, (H - 1) / 2.0])
        areas = stats[1:, cv2.CC_STAT_AREA].astype(np.float64)
        dist = np.linalg.norm(centroids[1:] - centre, axis=1)
        sal = areas / np.maximum(dist, 1.0)
        kept = int(np.argmax(sal)) if len(sal) else -1
        ys, xs = np.nonzero(comp == kept + 1) if kept >= 0 else (np.zeros(0, int), np.zeros(0, int))
        q = np.column_stack([labels[ys, xs] * PART_SPACING, iuv[ys, xs, 1] / 255.0, iuv[ys, xs, 2] / 255.0])
        d, idx = self.tree.query(q, k=1, distance_upper_bound=self.tau) if len(q) else (np.zeros(0), np.zeros(0, int))
        ok = np.isfinite(d)
        return MatchResult(
            pixels=np.column_stack([xs[ok], ys[ok]]).astype(np.int32), vertices=self.point_vertex[idx[ok]],
            distances=d[ok].astype(np.float32), people=count - 1, saliency=sal, kept=kept,
            accepted=int(ok.sum()) >= self.min_pairs,
        )  # fmt: skip


def save_matches(path: Path, res: MatchResult) -> None:
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, pixels=res.pixels, vertices=res.vertices, distances=res.distances,
                 saliency=res.saliency, kept=res.kept, accepted=res.accepted)  # fmt: skip
