"""Probing a motion input: its sha256, frame count and how far it moves, retargeted once
into the output's clip cache (read, never written, by ``--dry-run``). A bad input is
reported, never raised (the plan skips it)."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mocagen.errors import InputFileError, MocagenError
from mocagen.files import not_a_file, sha256_file
from mocagen.motion.clip import RetargetedClip
from mocagen.pipeline.disk_full import disk_full_error
from mocagen.pipeline.lock import DriverLink, guard_driver, release_driver
from mocagen.pipeline.worker import worker_template
from mocagen.retarget.cache import cache_path, clip_key, load_clip, read_or_retarget, used_map

CLIP_CACHE_DIR = Path("inputs") / "clips"  # the output's retargeted-clip cache (mocagen.retarget.cache)


@dataclass(frozen=True)
class ProbeTask:
    """One motion input to probe: path, expected sha256 (manifest) and the cache settings."""

    path: str
    expected_sha256: str | None
    out_dir: str
    template_path: str
    template_hash: str
    joint_map: str
    driver: DriverLink | None = None
    write_cache: bool = True  # False (--dry-run): a cached clip is read, a missing one retargeted in memory


def probe_motion(task: ProbeTask) -> dict[str, Any]:
    """sha256 and frame count of a motion, retargeted once into the output's clip cache.

    Returns ``{"ok": True, "sha256", "clip_frames", "source_fps", "joint_map", "cache",
    "motion_deg"}`` or ``{"ok": False, "reason"}`` for a bad input (never raises for one).
    """

    guard_driver(task.driver)
    target: Path | None = None
    try:
        if not os.path.isfile(task.path):
            raise InputFileError(task.path, None, "an existing motion file", not_a_file(task.path))
        digest = sha256_file(task.path)
        if task.expected_sha256 and digest != task.expected_sha256:
            raise InputFileError(task.path, "sha256", f"{task.expected_sha256[:16]}... (manifest)", f"{digest[:16]}...")
        template = worker_template(task.template_path, task.template_hash)
        key = clip_key(digest, task.template_hash, task.joint_map)
        target = cache_path(key, Path(task.out_dir) / CLIP_CACHE_DIR)
        cached = None if task.write_cache else _cached_clip(target)
        if cached is None:
            clip = read_or_retarget(task.path, template, key, target if task.write_cache else None, task.joint_map)
        else:
            clip = cached
    except MocagenError as exc:
        return {"ok": False, "reason": str(exc)}
    except OSError as exc:
        full = disk_full_error(exc, target or task.out_dir)
        if full is not None:
            raise full from exc
        return {"ok": False, "reason": f"{task.path}: {type(exc).__name__}: {exc}"}
    except Exception as exc:  # noqa: BLE001 - a reader bug on one bad file must not stop the build
        return {"ok": False, "reason": f"{task.path}: {type(exc).__name__}: {exc}"}
    finally:
        release_driver(task.driver)
    return {"ok": True, "sha256": digest, "clip_frames": clip.num_frames, "source_fps": clip.source_fps,
            "joint_map": used_map(clip), "cache": str(target), "motion_deg": motion_range_deg(clip.theta)}


def _cached_clip(path: Path) -> RetargetedClip | None:
    """The clip cached at ``path``, None when it is missing or unreadable (left as it is)."""
    try:
        return load_clip(path) if path.is_file() else None
    except InputFileError:
        return None


def motion_range_deg(theta: np.ndarray) -> float:
    """How far the clip moves: the largest angle (degrees) between any joint's rotation in
    any frame and in frame 0, root excluded. theta: (T, 58, 3) axis-angle. A T-pose-only
    file gives 0."""
    from mocagen.geometry.rotations import axis_angle_to_matrix

    rot = axis_angle_to_matrix(np.asarray(theta[:, 1:], np.float64))
    rel = np.einsum("tjab,jcb->tjac", rot, rot[0])
    cos = (np.trace(rel, axis1=-2, axis2=-1) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))).max(initial=0.0))
