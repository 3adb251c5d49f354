"""One (sequence, identity) clip -> per-frame images and ground truth.

``prepare_clip`` takes the retargeted clip, the frames to render and the clip's camera
(both chosen by the caller, ``mocagen.sampling.frames`` and ``mocagen.sampling.camera``),
grounds the body and checks, from the joints of every frame (FK only, cheap), that the
camera can frame the whole clip; a clip it rejects raises before anything is written.
``render_clip`` then poses, frames, rasterizes and annotates the frames in batches of
``BATCH`` (memory bounded) and yields complete frames for the shard writer.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import scipy.sparse as sp

from mocagen.body.ground import ground_clip, sole_vertices
from mocagen.body.lbs import ShapedBody, skin_vertices
from mocagen.errors import RenderError
from mocagen.shards.channels import stored_images

BATCH = 64
PELVIS = 1
# Joints-only framing check: no surface point lies further than this from the nearest joint.
BODY_RADIUS_M = 0.35


class FrameRenderer(Protocol):
    """Rasterizes one posed body: returns render outputs (mocagen.shards.channels.
    RENDER_OUTPUTS) by name: ``iuv`` and ``depth`` always, the others the recipe's channels
    are made from. ``gl_strings``: the shard attributes gl_vendor / gl_renderer / gl_version."""

    gl_strings: dict[str, str]

    def render(self, vertices: np.ndarray, K: np.ndarray, R: np.ndarray, t: np.ndarray) -> dict[str, np.ndarray]: ...

    def render_batch(self, vertices: np.ndarray, cameras: list[Any], expanded: bool = False) -> dict[str, np.ndarray]:
        """T frames at once: the same channels as render, stacked into (T, ...) arrays.
        ``expanded`` (only for a renderer with a ``vertex_index`` (N,) attribute):
        vertices are (T, N, 3) in that order."""
        ...


@dataclass(frozen=True)
class ClipInput:
    """What a worker needs for one clip (plain data, sent to remote workers)."""

    sequence_index: int
    identity_index: int
    sequence_id: str
    identity_id: str
    cache: str
    beta: np.ndarray
    source_fps: float
    tolerance: np.ndarray | None = None  # (58,) joint depth tolerance, metres (from the plan)
    split: str = ""  # the clip's split: sampling.pose_offsets applies to "train" clips only


def identity_tolerance(template: Any, beta: np.ndarray) -> np.ndarray:
    """(58,) float64 joint depth tolerance of body ``beta`` (render.groundtruth), metres."""
    from mocagen.render.groundtruth import joint_depth_tolerance

    return joint_depth_tolerance(template.shaped_vertices(beta), template.rest_joints(beta))


_PART_TABLES: dict[int, np.ndarray] = {}
_MEAN_BODIES: dict[int, tuple[ShapedBody, np.ndarray]] = {}


def _mean_body(template: Any) -> tuple[ShapedBody, np.ndarray]:
    """The template's mean body and sole vertices (body.ground), once per template."""
    key = id(template)
    if key not in _MEAN_BODIES:
        _MEAN_BODIES.clear()
        _MEAN_BODIES[key] = (ShapedBody(template, None), sole_vertices(template))
    return _MEAN_BODIES[key]


def part_table(template: Any) -> np.ndarray:
    """(58, 25) bool: parts each joint may be seen on (render.groundtruth.joint_part_sets);
    a joint without parts (the root) allows every part."""
    key = id(template)
    if key not in _PART_TABLES:
        from mocagen.render.groundtruth import joint_part_sets

        sets = joint_part_sets(template.skin_indices, template.skin_weights, template.faces,
                               template.face_parts, template.parents)
        table = np.zeros((len(sets), 25), bool)
        for j, parts in enumerate(sets):
            table[j, sorted(parts) if parts else slice(1, None)] = True
        _PART_TABLES.clear()
        _PART_TABLES[key] = table
    return _PART_TABLES[key]


def joints_visible(joints2d: np.ndarray, joints_depth: np.ndarray, depth: np.ndarray, tolerance: np.ndarray,
                   index: np.ndarray, allowed: np.ndarray, radius_px: int = 1) -> np.ndarray:
    """(J,) bool: a joint is visible when the rendered depth at its pixel is within its
    tolerance in front of it (render.groundtruth.joint_visibility) AND a pixel within
    ``radius_px`` shows one of its own parts, so a joint behind an arm that passes close in
    front of it (within the tolerance) is hidden.

    Args: joints2d (J, 2) px; joints_depth (J,) m; depth (H, W) m; tolerance (J,) m;
    index (H, W) part index I; allowed (J, 25) from part_table. T frames at once:
    joints2d (T, J, 2), joints_depth (T, J), depth and index (T, H, W) -> (T, J).
    """
    from mocagen.render.groundtruth import joint_visibility

    vis = joint_visibility(joints2d, joints_depth, depth, tolerance)
    one = index.ndim == 2
    idx = index[None] if one else index
    T, H, W = idx.shape
    P = np.asarray(joints2d).reshape(T, -1, 2)
    J = P.shape[1]
    d = np.arange(-radius_px, radius_px + 1)
    rows = np.clip(np.rint(P[..., 1]).astype(np.int64)[..., None, None] + d[:, None], 0, H - 1)
    cols = np.clip(np.rint(P[..., 0]).astype(np.int64)[..., None, None] + d[None, :], 0, W - 1)
    parts = idx[np.arange(T)[:, None, None, None], rows, cols].reshape(T, J, -1).astype(np.int64)
    on_part = allowed[np.arange(J)[None, :, None], parts].any(axis=2)
    out = vis.reshape(T, J) & on_part
    return out[0] if one else out


@dataclass
class ClipState:
    clip: ClipInput
    theta: np.ndarray  # (T, 58, 3) of the kept frames
    trans: np.ndarray  # (T, 3)
    frames: np.ndarray  # (T,) frame indices in the 30 fps clip
    camera: Any
    body: ShapedBody


class ClipMotion(Protocol):
    """The retargeted motion of a clip as the pipeline read it from ``ClipInput.cache``:
    theta (T, 58, 3), root_translation (T, 3), fps (30), num_frames (T)."""

    @property
    def theta(self) -> np.ndarray: ...
    @property
    def root_translation(self) -> np.ndarray: ...
    @property
    def fps(self) -> float: ...
    @property
    def num_frames(self) -> int: ...


def prepare_clip(template: Any, clip: ClipInput, motion: ClipMotion, frames: np.ndarray, camera: Any) -> ClipState:
    """Ground ``clip`` (its retargeted ``motion``) and check that ``camera`` (a
    mocagen.geometry.projection.Camera) frames its ``frames`` (K,) indices. Raises
    RenderError for a clip to skip."""
    from mocagen.geometry.projection import MIN_DEPTH_M

    theta = motion.theta[frames]
    body = ShapedBody(template, clip.beta)
    mean, soles = _mean_body(template)
    # grounded on every frame of the clip, so the kept frames do not depend on the stride
    trans = ground_clip(body, mean, soles, motion.theta, motion.root_translation, motion.fps)[frames].astype(np.float32)
    if camera.projection == "perspective":
        joints = body.world(theta, trans)[..., :3, 3]
        z = (joints @ camera.R.T + camera.t)[..., 2]
        if z.min() <= MIN_DEPTH_M + BODY_RADIUS_M:
            f = int(frames[int(np.argmin(z.min(axis=1)))])
            raise RenderError(f"{clip.sequence_id}: frame {f}: a joint comes {z.min():.2f} m from the camera "
                              f"(needs > {MIN_DEPTH_M + BODY_RADIUS_M:.2f} m); the camera cannot frame this clip")
    return ClipState(clip, theta, trans, frames, camera, body)


def keypoint_operator(body: ShapedBody) -> sp.csr_matrix:
    """(31, 4J) fused operator of LSP-14 then COCO-17 keypoints: the template's keypoint
    regressors applied to ``body``'s skinning operator, so that
    ``skin_vertices(op, world, rest_joints)`` gives the keypoints of T frames in one small
    product, without the vertices (regressor @ (S @ A) = (regressor @ S) @ A)."""
    t = body.template
    reg = sp.vstack([t.lsp14_regressor, t.coco17_regressor]).tocsr().astype(np.float64)
    return (reg @ body.operator.astype(np.float64)).astype(np.float32).tocsr()


def render_clip(state: ClipState, renderer: FrameRenderer, channels: tuple[str, ...],
                out_size: int) -> Iterator[dict[str, np.ndarray]]:
    """Pose, frame, rasterize and annotate the clip; yields dicts of <= BATCH complete frames
    of the stored ``channels`` (mocagen.shards.channels), ``out_size`` px square."""
    from mocagen.geometry.projection import frame_cameras, project_frames

    body, clip = state.body, state.clip
    template = body.template
    w = out_size
    channels = tuple(channels)
    # ~100 ms per body: computed once per identity at planning time, not once per clip.
    tolerance = clip.tolerance if clip.tolerance is not None else identity_tolerance(template, clip.beta)
    allowed = part_table(template)
    keypoints = keypoint_operator(body)
    # A renderer with a seam-split mesh (GL) takes vertices in its own order: skinning with
    # the operator's rows in that order makes them directly (no per-frame expansion).
    vertex_index = getattr(renderer, "vertex_index", None)
    skinning = body.operator if vertex_index is None else body.operator[vertex_index]
    T = len(state.frames)
    for lo in range(0, T, BATCH):
        hi = min(lo + BATCH, T)
        world = body.world(state.theta[lo:hi], state.trans[lo:hi])
        verts = skin_vertices(skinning, world, body.rest_joints)
        joints = world[..., :3, 3]
        kp = skin_vertices(keypoints, world, body.rest_joints).astype(np.float64)
        lsp, coco = kp[:, :14], kp[:, 14:]
        cams = frame_cameras(state.camera, joints, verts, out_size=w, root_index=PELVIS)
        images = renderer.render_batch(verts, cams, expanded=vertex_index is not None)
        K = np.stack([fc.K for fc in cams])
        R, t, proj = state.camera.R, state.camera.t, state.camera.projection
        n = hi - lo
        b: dict[str, np.ndarray] = {
            "pose": state.theta[lo:hi], "shape": np.broadcast_to(np.asarray(clip.beta, np.float32), (n, 50)),
            "root_translation": state.trans[lo:hi], "joints3d_world": joints,
            "joints2d": np.stack([fc.joints2d for fc in cams]).astype(np.float32),
            "joints3d_cam": joints @ R.T + t,
            "K": K, "R": np.broadcast_to(R, (n, 3, 3)), "t": np.broadcast_to(t, (n, 3)),
            "crop_box": np.stack([fc.box for fc in cams]),
            "weak_persp": np.stack([fc.weak_perspective for fc in cams]),
            "weak_persp_residual": np.array([fc.wp_residual_px for fc in cams]),
            "sequence_index": np.full(n, clip.sequence_index, np.int32),
            "identity_index": np.full(n, clip.identity_index, np.int32),
            "frame_index": state.frames[lo:hi].astype(np.int32),
            "source_fps": np.full(n, clip.source_fps, np.float32),
        }  # fmt: skip
        for name, points in (("lsp14", lsp), ("coco17", coco)):
            b[f"{name}_2d"], b[f"{name}_3d"] = project_frames(points, K, R, t, proj)
        b["joints_vis"] = joints_visible(b["joints2d"], b["joints3d_cam"][..., 2], images["depth"], tolerance,
                                         images["iuv"][..., 0], allowed).astype(np.uint8)
        yield {**stored_images(images, channels), **b}


def skeleton_attrs(template: Any) -> dict[str, Any]:
    """Shard attributes naming the joints and keypoints (mocagen.shards.schema.SKELETON_ATTRS):
    ``joint_names`` (58, the template's order), ``smpl24_index`` (24 joint indices, SMPL
    order), ``lsp14_names``, ``coco17_names`` (keypoint order of the regressors)."""
    from mocagen.body.regressors import COCO17_NAMES, LSP14_JOINTS
    from mocagen.body.skeleton import SMPL24_NAMES

    names = [str(n) for n in template.joint_names]
    missing = [n for n in SMPL24_NAMES if n not in names]
    if missing:
        raise RenderError(f"template {template.content_hash[:12]}: joint_names: expected the SMPL-24 joints, missing {missing}")
    return {
        "joint_names": tuple(names),
        "smpl24_index": np.array([names.index(n) for n in SMPL24_NAMES], np.int64),
        "lsp14_names": tuple(LSP14_JOINTS),
        "coco17_names": tuple(COCO17_NAMES),
    }
