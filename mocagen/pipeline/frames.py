"""One (sequence, identity) clip -> per-frame images and ground truth.

Two passes, both posing the body in batches (memory bounded by ``BATCH`` frames):
1. ground truth and framing of every frame (cheap: FK, skinning, projections); a clip
   whose camera cannot frame some frame is rejected before anything is written;
2. rasterize each frame and yield batches of complete frames for the shard writer.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from mocagen.errors import RecipeError
from mocagen.recipe.schema import Recipe
from mocagen.sampling.split import derive_rng

BATCH = 64
PELVIS = 1
LOOK_AT_HEIGHT_M = 0.9  # look-at point above the mean root position (roughly the pelvis)


class FrameRenderer(Protocol):
    """Rasterizes one posed body: returns ``iuv`` (H, W, 3) uint8 and, when asked,
    ``depth`` (H, W) float32 metres (0 = background), ``face_id`` (H, W) int32 (-1 =
    background), ``barycentric`` (H, W, 3) float32."""

    def render(self, vertices: np.ndarray, K: np.ndarray, R: np.ndarray, t: np.ndarray) -> dict[str, np.ndarray]: ...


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


def camera_spec(recipe: Recipe) -> Any:
    """mocagen.sampling.camera.CameraSpec of a recipe (person_px scaled to the resolution)."""
    from mocagen.sampling.camera import CameraSpec, Uniform

    c = recipe.sampling.camera
    w, h = recipe.render.resolution
    if w != h:
        raise RecipeError(f"{recipe.source_path}: render.resolution: expected a square [S, S] (the crop is square), found [{w}, {h}]")
    px = c.person_px or (150.0 * w / 224.0, 180.0 * w / 224.0)
    return CameraSpec(
        azimuth_deg=Uniform(*c.azimuth_deg), elevation_deg=Uniform(*c.elevation_deg),
        distance_m=Uniform(*c.distance_m), fov_deg=Uniform(*c.fov_deg), roll_deg=Uniform(*c.roll_deg),
        person_px=Uniform(*px), image_size=tuple(c.image_size), out_size=int(w), projection=c.projection,
    )  # fmt: skip


def sample_clip_camera(recipe: Recipe, spec: Any, clip: ClipInput, root_translation: np.ndarray) -> Any:
    """The clip's camera, seeded by (seed, sequence id[, identity id])."""
    from mocagen.sampling.camera import sample_camera

    keys = (clip.sequence_id,) if recipe.sampling.camera.per == "sequence" else (clip.sequence_id, clip.identity_id)
    look_at = np.asarray(root_translation, np.float64).mean(axis=0) + [0.0, LOOK_AT_HEIGHT_M, 0.0]
    return sample_camera(derive_rng(recipe.seed, "camera", *keys), spec, look_at)


def frame_indices(num_frames: int, recipe: Recipe) -> np.ndarray:
    idx = np.arange(0, num_frames, recipe.sampling.frame_stride)
    return idx if recipe.sampling.max_frames is None else idx[: recipe.sampling.max_frames]


def _regress(reg: Any, vertices: np.ndarray) -> np.ndarray:
    """(K, V) sparse regressor, (T, V, 3) vertices -> (T, K, 3) float64."""
    T, V, _ = vertices.shape
    flat = np.asarray(vertices, np.float64).transpose(1, 0, 2).reshape(V, T * 3)
    return np.asarray(reg @ flat).reshape(-1, T, 3).transpose(1, 0, 2)


def _project(points: np.ndarray, K: np.ndarray, R: np.ndarray, t: np.ndarray, projection: str) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) world -> (N, 2) pixels, (N, 3) camera coordinates."""
    cam = points @ R.T + t
    xy = cam[:, :2] if projection == "orthographic" else cam[:, :2] / cam[:, 2:3]
    uv = xy @ K[:2, :2].T + K[:2, 2]
    return uv, cam


def clip_ground_truth(template: Any, recipe: Recipe, spec: Any, clip: ClipInput,
                      theta: np.ndarray, trans: np.ndarray, frames: np.ndarray) -> dict[str, np.ndarray]:
    """Per-frame ground truth of the frames ``frames`` of a clip (arrays with leading T)."""
    from mocagen.body.lbs import pose_body
    from mocagen.sampling.camera import frame_camera

    camera = sample_clip_camera(recipe, spec, clip, trans[frames])
    out_size = spec.out_size
    T = len(frames)
    gt: dict[str, np.ndarray] = {k: np.zeros((T, *s), np.float32) for k, s in (
        ("pose", (58, 3)), ("root_translation", (3,)), ("joints3d_world", (58, 3)), ("joints3d_cam", (58, 3)),
        ("joints2d", (58, 2)), ("lsp14_2d", (14, 2)), ("lsp14_3d", (14, 3)), ("coco17_2d", (17, 2)),
        ("coco17_3d", (17, 3)), ("K", (3, 3)), ("R", (3, 3)), ("t", (3,)), ("weak_persp", (3,)),
        ("weak_persp_residual", ()), ("crop_box", (4,)))}  # fmt: skip
    gt["pose"][:] = theta[frames]
    gt["root_translation"][:] = trans[frames]
    for lo in range(0, T, BATCH):
        sl = slice(lo, min(lo + BATCH, T))
        body = pose_body(template, theta[frames[sl]], clip.beta, trans[frames[sl]])
        lsp = _regress(template.lsp14_regressor, body.vertices)
        coco = _regress(template.coco17_regressor, body.vertices)
        for j, i in enumerate(range(sl.start, sl.stop)):
            fc = frame_camera(camera, body.joints[j], body.vertices[j], out_size=out_size, root_index=PELVIS)
            gt["joints3d_world"][i] = body.joints[j]
            gt["joints2d"][i], gt["joints3d_cam"][i] = _project(body.joints[j].astype(np.float64), fc.K, fc.R, fc.t, fc.projection)
            gt["lsp14_2d"][i], gt["lsp14_3d"][i] = _project(lsp[j], fc.K, fc.R, fc.t, fc.projection)
            gt["coco17_2d"][i], gt["coco17_3d"][i] = _project(coco[j], fc.K, fc.R, fc.t, fc.projection)
            gt["K"][i], gt["R"][i], gt["t"][i] = fc.K, fc.R, fc.t
            gt["weak_persp"][i], gt["weak_persp_residual"][i] = fc.weak_perspective, fc.wp_residual_px
            gt["crop_box"][i] = fc.box
    gt["joints_vis"] = np.zeros((T, 58), np.uint8)  # from the rendered depth, in render_batches
    gt["shape"] = np.broadcast_to(np.asarray(clip.beta, np.float32), (T, 50)).copy()
    gt["sequence_index"] = np.full(T, clip.sequence_index, np.int32)
    gt["identity_index"] = np.full(T, clip.identity_index, np.int32)
    gt["frame_index"] = frames.astype(np.int32)
    gt["source_fps"] = np.full(T, clip.source_fps, np.float32)
    return gt


def render_batches(template: Any, renderer: FrameRenderer, recipe: Recipe, clip: ClipInput,
                   theta: np.ndarray, trans: np.ndarray, frames: np.ndarray,
                   gt: dict[str, np.ndarray]) -> Iterator[dict[str, np.ndarray]]:
    """Rasterize the clip's frames; yields dicts of complete frames (<= BATCH each)."""
    from mocagen.body.lbs import pose_body
    from mocagen.render.groundtruth import joint_depth_tolerance, joint_visibility

    w, h = recipe.render.resolution
    channels = recipe.render.channels
    T = len(frames)
    tolerance = joint_depth_tolerance(template.shaped_vertices(clip.beta), template.rest_joints(clip.beta))
    for lo in range(0, T, BATCH):
        hi = min(lo + BATCH, T)
        body = pose_body(template, theta[frames[lo:hi]], clip.beta, trans[frames[lo:hi]])
        n = hi - lo
        batch: dict[str, np.ndarray] = {k: v[lo:hi].copy() if k == "joints_vis" else v[lo:hi] for k, v in gt.items()}
        batch["iuv"] = np.zeros((n, h, w, 3), np.uint8)
        if "depth" in channels:
            batch["depth"] = np.zeros((n, h, w), np.uint16)
        if "face_id" in channels:
            batch["face_id"] = np.full((n, h, w), -1, np.int32)
            batch["barycentric"] = np.zeros((n, h, w, 3), np.float16)
        for j in range(n):
            i = lo + j
            img = renderer.render(body.vertices[j], gt["K"][i].astype(np.float64), gt["R"][i].astype(np.float64),
                                  gt["t"][i].astype(np.float64))
            batch["iuv"][j] = img["iuv"]
            vis = joint_visibility(gt["joints2d"][i], gt["joints3d_cam"][i, :, 2], img["depth"], tolerance)
            batch["joints_vis"][j] = vis.astype(np.uint8)
            if "depth" in channels:
                batch["depth"][j] = np.clip(np.rint(img["depth"] * 1000.0), 0, 65535).astype(np.uint16)
            if "face_id" in channels:
                batch["face_id"][j] = img["face_id"]
                batch["barycentric"][j] = img["barycentric"]
        yield batch
