"""DensePose-style IUV atlas of the body template: 24 parts, one disc chart each.

Part numbering is DensePose's (../shared/docs/CONVENTIONS.md). Which of each pair is
which is mocagen's choice, fixed here and in docs/template.md ("IUV atlas"), and follows the
most used third-party table (DensePose-COCO tools, e.g. ``DP_partIdx``):

====  ===========================  ====  ===========================
I     part                         I     part
====  ===========================  ====  ===========================
1     torso back                   2     torso front
3     right hand                   4     left hand
5     left foot                    6     right foot
7     upper leg right, back        9     upper leg right, front
8     upper leg left, back         10    upper leg left, front
11    lower leg right, back        13    lower leg right, front
12    lower leg left, back         14    lower leg left, front
15    upper arm left, front        17    upper arm left, back
16    upper arm right, front       18    upper arm right, back
19    lower arm left, back         21    lower arm left, front
20    lower arm right, back        22    lower arm right, front
23    head right half (x < 0)      24    head left half (x > 0)
====  ===========================  ====  ===========================

"Right" is the person's right (-X in the template frame). Segments come from the
skin weights summed per body segment (the neck belongs to the head, as in DensePose;
collars, spine and pelvis to the torso; the shoulder joint's skin to the upper arm).
Front/back is the side of the limb's coronal plane (the plane through the segment's
centroid containing the bone and the direction orthogonal to both the bone and +Z) in
the rest pose; the torso's front/back cut follows the torso's mid-depth per height.

Charts: (U, V) in [0, 1] per part in DensePose's layout (atlas version 2,
``atlas_layout``): a least-squares conformal map (``uv.lscm``; hands and feet first cut
open towards each finger and toe tip), then oriented and spanned as DensePose's chart of
that part (U along torso, limbs and feet, V along hands and head); hands laid out as an
opened glove. Right charts are not mirror copies of the left ones: ``uv_flip`` (25, 2, 3),
derived from the mirror faces, maps (U, V) under a horizontal mirror (``flip_iuv``).
Version 1 (V along every part, right charts mirror copies) is ``build_atlas(..., version=1)``.
Closed extra shells (eyeballs, teeth) get the
part and the (U, V) of the nearest skin vertex; they are not charts of their own.
"""


from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from mocagen.body import uv as uvlib
from mocagen.body.atlas_layout import (
    ATLAS_VERSION,
    HAND_PARTS,
    apply_uv_flip,
    glove_chart,
    orient_chart,
    uv_flip_table,
    v1_uv_flip,
)
from mocagen.body.atlas_parts import (
    JOINT_INDEX,
    NUM_PARTS,
    PART_FLIP,
    PART_NAMES,
    SEGMENTS,
    TORSO_PARTS,
    assign_parts,
    face_mirror,
    mirror_corners,
    part_axis,
    skin_faces,
    vertex_mirror,
)  # fmt: skip
from mocagen.body.atlas_report import atlas_failures, atlas_report
from mocagen.body.template import Template, template_hash
from mocagen.errors import TemplateError

__all__ = ["ATLAS_VERSION", "Atlas", "PART_FLIP", "PART_NAMES", "TORSO_PARTS", "NUM_PARTS", "SEGMENTS", "atlas_failures", "atlas_report",
           "build_atlas", "build_corner_uv", "flip_iuv", "rechart", "v1_uv_flip"]  # fmt: skip


@dataclass
class Atlas:
    """The IUV atlas of a template.

    face_parts: (F,) uint8 part 1..24; corner_uv: (F, 3, 2) float32 (U, V) in [0, 1] per face
    corner; vertex_flip: (V,) int64 mirror vertex; uv_flip: (25, 2, 3) float32 per-part
    affine (U, V) map of a mirror (atlas_layout.uv_flip_table); part_flip: (25,) int64 label
    permutation of a mirror (PART_FLIP); version: the chart layout (ATLAS_VERSION);
    report: atlas_report() of the result.
    """

    face_parts: np.ndarray
    corner_uv: np.ndarray
    vertex_flip: np.ndarray
    uv_flip: np.ndarray
    part_flip: np.ndarray = field(default_factory=lambda: PART_FLIP.copy())
    version: int = ATLAS_VERSION
    report: dict[str, Any] = field(default_factory=dict)


CUT_PARTS = (3, 4, 5, 6)  # hands and feet: cut open towards finger and toe tips


def _primary_parts() -> list[int]:
    """Parts whose chart is computed (torso and left side); the others are mirror copies."""
    return [p for p in range(1, NUM_PARTS + 1) if PART_FLIP[p] == p or "left" in PART_NAMES[p]]


def _align_with_axis(uv: np.ndarray, along: np.ndarray) -> np.ndarray:
    """Rotate uv (N, 2) so that V grows with ``along`` (N,), the 3D position along the axis."""
    s = along - along.mean()
    g = (s[:, None] * (uv - uv.mean(0))).sum(0)
    r = np.pi / 2 - np.arctan2(g[1], g[0])
    rot = np.array([[np.cos(r), -np.sin(r)], [np.sin(r), np.cos(r)]])
    return uv @ rot.T


def _chart(vertices: np.ndarray, faces: np.ndarray, part: int, joints: np.ndarray, vertex_flip: np.ndarray) -> np.ndarray:
    """Conformal chart of one torso or left-side part: faces (Fp, 3) -> (Fp, 3, 2) corner uv in [0, 1]."""
    # 1. Hands and feet are cut open towards their tips; other parts flatten as they are.
    if part in CUT_PARTS:
        cfaces, to_old = uvlib.split_corners(faces, uvlib.extremity_cut(vertices, faces))
    else:
        to_old, inverse = np.unique(faces, return_inverse=True)
        cfaces = inverse.reshape(-1, 3)
    cverts = vertices[to_old]
    # 2. LSCM pinned at the two ends of the axis (on the mirror line for the torso).
    a, b = (joints[JOINT_INDEX[j]] for j in part_axis(part))
    along = cverts @ ((b - a) / np.linalg.norm(b - a))
    candidates = np.flatnonzero(vertex_flip[to_old] == to_old) if part in TORSO_PARTS else np.arange(len(to_old))
    pins = candidates[[along[candidates].argmin(), along[candidates].argmax()]]
    pin_uv = np.array([[0.0, 0.0], [0.0, float(np.linalg.norm(cverts[pins[1]] - cverts[pins[0]]))]])
    uv = uvlib.lscm(cverts, cfaces, pins, pin_uv)
    if np.median(uvlib.signed_uv_area(uv[cfaces])) < 0:  # charts as seen from outside
        uv[:, 0] *= -1
    fixed = np.zeros(len(uv), bool)
    fixed[pins] = True
    uv = uvlib.untangle(uv, cfaces, fixed)
    if part in TORSO_PARTS:  # exactly symmetric about U = 0: average with the mirror image
        local = np.full(len(vertices), -1, dtype=np.int64)
        local[to_old] = np.arange(len(to_old))
        uv = 0.5 * (uv + uv[local[vertex_flip[to_old]]] * np.array([-1.0, 1.0]))
    else:
        uv = _align_with_axis(uv, along)
    return _normalize(uv[cfaces], centre_u=0.0 if part in TORSO_PARTS else None)


def _normalize(corner_uv: np.ndarray, centre_u: float | None, margin: float = 0.02) -> np.ndarray:
    """Scale (Fp, 3, 2) uv uniformly into [margin, 1 - margin]^2, centred; a given U centre
    (the torso's mirror line) lands on U = 0.5 exactly."""
    flat = corner_uv.reshape(-1, 2)
    lo, hi = flat.min(0), flat.max(0)
    centre = 0.5 * (lo + hi)
    if centre_u is not None:
        half_u = np.abs(flat[:, 0] - centre_u).max()
        centre[0], lo[0], hi[0] = centre_u, centre_u - half_u, centre_u + half_u
    scale = (1.0 - 2.0 * margin) / max(float((hi - lo).max()), 1e-12)
    return 0.5 + (corner_uv - centre) * scale


def _conformal_uv(
    vertices: np.ndarray, faces: np.ndarray, face_parts: np.ndarray, joints: np.ndarray, vertex_flip: np.ndarray,
    skin: np.ndarray, mirror: np.ndarray, corner: np.ndarray,
) -> np.ndarray:
    """(F, 3, 2) float64 conformal charts of the skin faces, V along each part: computed on
    the torso and left parts, copied to the right parts through the mirror faces."""
    out = np.zeros((len(faces), 3, 2), dtype=np.float64)
    primary = _primary_parts()
    for part in primary:
        mask = (face_parts == part) & skin
        out[mask] = _chart(vertices, faces[mask], part, joints, vertex_flip)
    rest = ~np.isin(face_parts, primary)
    if (mirror[rest] < 0).any():
        raise TemplateError(
            f"template mesh: {int((mirror[rest] < 0).sum())} right-side faces have no mirror face; "
            "the atlas needs a left/right symmetric mesh"
        )
    out[rest] = out[mirror[rest][:, None], corner[rest]]
    return out


def _extra_shell_uv(vertices: np.ndarray, faces: np.ndarray, face_parts: np.ndarray, skin: np.ndarray,
                    uv: np.ndarray, parts: list[int]) -> None:
    """Faces of closed extra shells (eyeballs, teeth) of ``parts`` take, in place, the uv
    of the nearest skin vertex of their part."""
    for part in parts:
        mask = (face_parts == part) & skin
        extra = (face_parts == part) & ~skin
        if extra.any():
            vertex_uv = np.zeros((len(vertices), 2))
            vertex_uv[faces[mask].ravel()] = uv[mask].reshape(-1, 2)
            own = np.unique(faces[mask])
            near = own[cKDTree(vertices[own]).query(vertices[faces[extra]].reshape(-1, 3))[1]]
            uv[extra] = vertex_uv[near].reshape(-1, 3, 2)


def build_corner_uv(
    vertices: np.ndarray, faces: np.ndarray, face_parts: np.ndarray, joints: np.ndarray, vertex_flip: np.ndarray,
    version: int = ATLAS_VERSION,
) -> tuple[np.ndarray, np.ndarray]:
    """(F, 3, 2) float32 corner uv and the (25, 2, 3) uv flip table (``uv_flip_table``).

    version 2 (DensePose's layout, atlas_layout): each skin chart is the part's conformal
    chart oriented and spanned as LAYOUT says, hands opened as gloves. version 1: the
    conformal charts as they are, V along every part, right charts mirror copies of the
    left. Closed extra shells take the uv of the nearest skin vertex of their part (torso
    and left parts; the right parts' through the mirror)."""
    skin = skin_faces(faces)
    mirror, corner = mirror_corners(faces, vertex_flip)
    out = _conformal_uv(vertices, faces, face_parts, joints, vertex_flip, skin, mirror, corner)
    if version == 2:
        for part in range(1, NUM_PARTS + 1):
            m = (face_parts == part) & skin
            if part in HAND_PARTS:
                out[m] = glove_chart(part, vertices, faces[m], joints)
            else:
                out[m] = orient_chart(part, out[m], vertices[faces[m]], joints, symmetric=part in TORSO_PARTS)
    elif version != 1:
        raise ValueError(f"atlas version: expected 1 or 2, found {version}")
    table = uv_flip_table(faces, face_parts, out, vertex_flip, use=skin)
    primary = _primary_parts()
    _extra_shell_uv(vertices, faces, face_parts, skin, out, primary)
    rest = ~np.isin(face_parts, primary) & ~skin
    src = out[mirror[rest][:, None], corner[rest]]
    out[rest] = apply_uv_flip(src, face_parts[rest], table)
    return np.clip(out, 0.0, 1.0).astype(np.float32), table


def _checked_flip(vertices: np.ndarray, faces: np.ndarray, vertex_flip: np.ndarray | None) -> np.ndarray:
    """The mirror vertex map, checked: an involution under which every face has a mirror face."""
    flip = vertex_mirror(vertices) if vertex_flip is None else np.asarray(vertex_flip, np.int64)
    if flip.shape != (len(vertices),) or flip.min() < 0 or flip.max() >= len(vertices):
        raise TemplateError(f"atlas: vertex_flip: expected ({len(vertices)},) indices, found shape {flip.shape}")
    not_involution = int((flip[flip] != np.arange(len(vertices))).sum())
    no_mirror = int((face_mirror(faces, flip) < 0).sum())
    if not_involution or no_mirror:
        raise TemplateError(
            f"atlas: the mesh is not left/right symmetric: {not_involution} vertices whose mirror's mirror is "
            f"another vertex, {no_mirror} faces without a mirror face; pass the template's own vertex_flip"
        )
    return flip


def build_atlas(
    vertices: np.ndarray,
    faces: np.ndarray,
    skin_weights: np.ndarray,
    joints: np.ndarray,
    vertex_flip: np.ndarray | None = None,
    version: int = ATLAS_VERSION,
) -> Atlas:
    """The DensePose-style atlas of a left/right symmetric template.

    Args:
        vertices: (V, 3) rest vertices (metres, Y up, facing +Z, left = +X).
        faces: (F, 3) int triangles, counter-clockwise from outside; skin_weights: (V, 58)
        dense, rows summing to 1, skeleton.JOINT_NAMES order; joints: (58, 3) rest joints.
        vertex_flip: (V,) mirror vertex of each vertex; default: the nearest vertex of the
        x-mirrored mesh. The mesh is symmetrized through it first (v + mirror(v[flip])) / 2,
        so a body that is symmetric only up to a fraction of a millimetre gets exact tables.
        version: 2, DensePose's chart layout (atlas_layout); 1, the conformal charts with V
        along every part (what templates of format 1 hold).
    Returns:
        Atlas; deterministic (no randomness).
    Raises:
        TemplateError when the mesh has no consistent left/right mirror.
    """
    vertices = np.asarray(vertices, np.float64)
    faces = np.asarray(faces, np.int64)
    joints = np.asarray(joints, np.float64)
    vertex_flip = _checked_flip(vertices, faces, vertex_flip)
    sym = 0.5 * (vertices + vertices[vertex_flip] * np.array([-1.0, 1.0, 1.0]))
    weights = np.asarray(skin_weights, np.float64)
    parts = assign_parts(sym, faces, weights, joints, vertex_flip)
    corner_uv, uv_flip = build_corner_uv(sym, faces, parts, joints, vertex_flip, version)
    face_parts = parts.astype(np.uint8)
    report = atlas_report(vertices, faces, face_parts, corner_uv, vertex_flip, uv_flip)
    return Atlas(face_parts, corner_uv, vertex_flip, uv_flip.astype(np.float32), PART_FLIP.copy(), version, report)


def rechart(template: Template, version: int = ATLAS_VERSION) -> Template:
    """The template with its atlas rebuilt (parts, charts, flip tables) from its own geometry
    (rest vertices, faces, skin weights, rest joints, vertex_flip): same body, new
    face_parts / corner_uv / uv_flip / atlas_version, meta["atlas"] the new report, and
    its content hash. numpy + scipy only; deterministic. ``mocagen template build``
    makes its atlas this way, so rechart of a format-1 template gives the same file."""
    atlas = build_atlas(template.vertices, template.faces, template.skin_matrix.toarray(),
                        template.joint_template, template.vertex_flip, version)  # fmt: skip
    out = dataclasses.replace(
        template, face_parts=atlas.face_parts, corner_uv=atlas.corner_uv, uv_flip=atlas.uv_flip,
        part_flip=atlas.part_flip, vertex_flip=atlas.vertex_flip, atlas_version=version,
        meta={**template.meta, "atlas": atlas.report}, content_hash="",
    )  # fmt: skip
    return dataclasses.replace(out, content_hash=template_hash(out))


def flip_iuv(iuv: np.ndarray, uv_flip: np.ndarray) -> np.ndarray:
    """Horizontal mirror of 8-bit IUV images (..., H, W, 3) uint8 (channels I, U*255, V*255),
    one image or a batch, through a template's ``uv_flip`` (25, 2, 3) table.

    x -> W - 1 - x; I -> PART_FLIP[I]; (U, V) -> uv_flip[I'] @ (U, V, 1) on the new label I'
    (axis swaps and reflections: U -> 255 - U and the like, exact in 8 bits).
    """
    iuv = np.asarray(iuv)
    if iuv.ndim < 3 or iuv.shape[-1] != 3 or iuv.dtype != np.uint8:
        raise ValueError(f"flip_iuv: expected (..., H, W, 3) uint8 IUV, found {iuv.shape} {iuv.dtype}")
    if iuv[..., 0].max(initial=0) > NUM_PARTS:
        raise ValueError(f"flip_iuv: part labels above {NUM_PARTS} (found {int(iuv[..., 0].max())})")
    table = np.rint(np.asarray(uv_flip, np.float64) * np.array([1.0, 1.0, 255.0])).astype(np.int64)
    if table.shape != (NUM_PARTS + 1, 2, 3):
        raise ValueError(f"flip_iuv: uv_flip: expected a (25, 2, 3) table, found {table.shape}")
    out = iuv[..., ::-1, :].copy()
    labels = PART_FLIP[out[..., 0]]
    m = table[labels]  # (..., 2, 3) on the 0..255 scale
    uv = out[..., 1:].astype(np.int64)
    new = (m[..., :2] * uv[..., None, :]).sum(-1) + m[..., 2]  # (..., 2)
    out[..., 0] = labels.astype(np.uint8)
    out[..., 1:] = np.clip(new, 0, 255).astype(np.uint8)
    return out
