"""Motion clip data formats shared by the readers (``mocagen.motion``) and the
retargeter (``mocagen.retarget``). See docs/motion.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mocagen.errors import InputFileError

# Longest clip accepted, after resampling to 30 fps (10 minutes): a few header bytes
# ("Frame Time: 100000") must not turn into millions of resampled frames.
CLIP_FPS = 30.0
MAX_CLIP_SECONDS = 600.0
MAX_CLIP_FRAMES = int(MAX_CLIP_SECONDS * CLIP_FPS)


def resampled_frames(num_frames: int, fps: float, out_fps: float = CLIP_FPS) -> int:
    """Frames of a ``num_frames`` clip at ``fps`` once resampled to ``out_fps`` (same span)."""
    return int(np.floor((num_frames - 1) * out_fps / fps + 1e-6)) + 1 if num_frames > 1 else 1


def check_clip_length(path: str, num_frames: int, fps: float, where: object = None) -> None:
    """Raise InputFileError naming ``path`` when the clip, resampled to 30 fps, would exceed
    MAX_CLIP_FRAMES (MAX_CLIP_SECONDS)."""
    seconds = (num_frames - 1) / fps if num_frames > 1 else 0.0
    if not np.isfinite(seconds) or seconds > MAX_CLIP_SECONDS:
        n = resampled_frames(num_frames, fps) if np.isfinite(seconds) else "inf"
        raise InputFileError(
            path, where, f"a clip of at most {MAX_CLIP_SECONDS:g} s ({MAX_CLIP_FRAMES} frames at 30 fps)",
            f"{num_frames} frames at {fps:g} fps = {seconds:g} s ({n} frames at 30 fps)",
        )



@dataclass
class SourceClip:
    """A motion as read from a file, in the source skeleton's own terms.

    Attributes:
        path: the file it came from.
        sha256: hex digest of the file's bytes.
        joint_names: (J,) source joint names, prefixes such as ``mixamorig5:`` kept.
        parents: (J,) int64, -1 for the root; ``parents[i] < i``.
        offsets: (J, 3) float64 rest offset of each joint from its parent, **metres**,
            in the parent's rest frame (the root's offset is its rest position).
        rest_rotations: (J, 3, 3) float64 local rotation of each joint in the file's
            rest pose (identity for BVH; FBX: PreRotation @ rest Lcl Rotation @ PostRotation).
        rotations: (T, J, 3, 3) float64 full local rotation of each joint per frame
            (FBX: PreRotation and PostRotation already folded in), so that
            ``world_j = world_parent @ [rotations[:, j] | offset_j]`` for j > 0.
        root_translation: (T, 3) float64 root position per frame, metres, source axes.
        local_translations: (T, J, 3) float64 or None: per-frame local translations
            for files that animate them (BVH 6-channel joints); None means ``offsets``.
        fps: frames per second of the file.
        up_axis: "y" or "z": the source's up axis.
        unit_scale: metres per source unit that was applied to every length.
        meta: free-form provenance (format, units source, warnings, stack name ...).
    """

    path: str
    sha256: str
    joint_names: list[str]
    parents: np.ndarray
    offsets: np.ndarray
    rest_rotations: np.ndarray
    rotations: np.ndarray
    root_translation: np.ndarray
    fps: float
    up_axis: str = "y"
    unit_scale: float = 1.0
    local_translations: np.ndarray | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def num_frames(self) -> int:
        return int(self.rotations.shape[0])

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)


@dataclass
class RetargetedClip:
    """A motion on the 58-joint template (mocagen.body.skeleton).

    Attributes:
        theta: (T, 58, 3) float32 axis-angle local rotations in the template's
            world-aligned rest frames.
        root_translation: (T, 3) float32 metres, Y up: world position offset of
            joint 0 (``root``) from its rest position.
        fps: 30.0 after resampling.
        coverage: (58,) bool, True where the source drove the joint.
        source_path, source_sha256, source_fps, joint_map: provenance.
        meta: free-form (template hash, warnings, ...).
    """

    theta: np.ndarray
    root_translation: np.ndarray
    fps: float
    coverage: np.ndarray
    source_path: str
    source_sha256: str
    source_fps: float
    joint_map: str
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def num_frames(self) -> int:
        return int(self.theta.shape[0])
