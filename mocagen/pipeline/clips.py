"""Motion clips on the template: read (BVH / FBX through the retargeter, or a
pre-retargeted ``.npz``) once at planning time and cached in the output directory
(``inputs/clips/SHA-TEMPLATE.npz``) so shard jobs on any worker read the same arrays.

Pre-retargeted ``.npz`` motion (an input format of its own): ``theta`` (T, 58, 3)
float32 axis-angle, ``root_translation`` (T, 3) float32 metres, ``fps`` scalar,
optional ``source_fps``.
"""

from __future__ import annotations

import importlib
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mocagen.errors import InputFileError, MocagenError
from mocagen.files import atomic_path

NUM_JOINTS = 58
MAX_FRAMES = 1_000_000
_MAX_MEMBER_BYTES = 1 << 30


@dataclass(frozen=True)
class LoadedClip:
    """theta (T, 58, 3) float32, root_translation (T, 3) float32, fps, source_fps."""

    theta: np.ndarray
    root_translation: np.ndarray
    fps: float
    source_fps: float

    @property
    def num_frames(self) -> int:
        return int(self.theta.shape[0])


def read_clip_npz(path: str | os.PathLike[str]) -> LoadedClip:
    """Read a pre-retargeted ``.npz`` (or a cache file); InputFileError when malformed."""
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as zf:
            for info in zf.infolist():
                if info.file_size > _MAX_MEMBER_BYTES:
                    raise InputFileError(path, info.filename, "a member under 1 GiB", f"{info.file_size} bytes")
        with np.load(path, allow_pickle=False) as npz:
            missing = [k for k in ("theta", "root_translation", "fps") if k not in npz.files]
            if missing:
                raise InputFileError(path, None, "keys theta, root_translation, fps", f"missing {missing}")
            theta = np.asarray(npz["theta"], np.float32)
            trans = np.asarray(npz["root_translation"], np.float32)
            fps = float(npz["fps"])
            source_fps = float(npz["source_fps"]) if "source_fps" in npz.files else fps
    except (zipfile.BadZipFile, ValueError, OSError) as exc:
        raise InputFileError(path, None, "a readable .npz motion", f"{type(exc).__name__}: {exc}") from exc
    T = theta.shape[0] if theta.ndim == 3 else -1
    if theta.shape != (T, NUM_JOINTS, 3) or not 0 < T <= MAX_FRAMES:
        raise InputFileError(path, "theta", f"shape (T, {NUM_JOINTS}, 3) with 1 <= T <= {MAX_FRAMES}", theta.shape)
    if trans.shape != (T, 3):
        raise InputFileError(path, "root_translation", f"shape ({T}, 3)", trans.shape)
    if not (np.isfinite(theta).all() and np.isfinite(trans).all()):
        raise InputFileError(path, None, "finite theta and root_translation", "NaN or inf values")
    if not 0 < fps <= 1000:
        raise InputFileError(path, "fps", "0 < fps <= 1000", fps)
    return LoadedClip(theta, trans, fps, source_fps)


def write_clip_npz(path: Path, clip: LoadedClip) -> None:
    """Atomic write of a cache file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, theta=clip.theta, root_translation=clip.root_translation,
                 fps=np.float64(clip.fps), source_fps=np.float64(clip.source_fps))


def retarget_motion(path: str, template: Any, joint_map: str = "auto") -> LoadedClip:
    """BVH / FBX -> the template's 58 joints at 30 fps, through ``mocagen.retarget``."""
    from mocagen.errors import require

    require("mocagen.retarget", "dev", "retargeting motion files")
    fn = None
    for module in ("mocagen.retarget", "mocagen.retarget.cache"):
        try:
            fn = getattr(importlib.import_module(module), "retarget_file", None)
        except ImportError:
            continue
        if fn is not None:
            break
    if fn is None:
        raise MocagenError("mocagen.retarget provides no retarget_file(); this build cannot read BVH/FBX motions")
    kwargs: dict[str, Any] = {} if joint_map == "auto" else {"joint_map": joint_map}
    rc = fn(path, template, **kwargs)
    return LoadedClip(
        theta=np.asarray(rc.theta, np.float32),
        root_translation=np.asarray(rc.root_translation, np.float32),
        fps=float(rc.fps),
        source_fps=float(getattr(rc, "source_fps", rc.fps)),
    )


def cache_path(out_dir: Path, sha256: str, template_hash: str) -> Path:
    return out_dir / "inputs" / "clips" / f"{sha256[:24]}-{template_hash[:12]}.npz"


def load_or_retarget(path: str, sha256: str, out_dir: Path, template: Any, template_hash: str,
                     joint_map: str = "auto") -> tuple[LoadedClip, Path]:
    """The clip of a motion file, from the output's cache or computed and cached."""
    cached = cache_path(out_dir, sha256, template_hash)
    if cached.is_file():
        try:
            return read_clip_npz(cached), cached
        except InputFileError:
            cached.unlink(missing_ok=True)  # a damaged cache entry is recomputed
    clip = read_clip_npz(path) if path.lower().endswith(".npz") else retarget_motion(path, template, joint_map)
    write_clip_npz(cached, clip)
    return clip, cached
