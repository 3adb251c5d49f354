"""Retargeted clips on disk: ``save_clip`` / ``load_clip`` (.npz) and the cache.

Cache file: ``$MOCAGEN_CACHE/clips/<file sha256[:20]>-<key[:16]>.npz`` where key hashes
the template content hash, the joint map (``auto``, a built-in name + its table, or
the YAML file's bytes), the unit override and the transfer version. Written to
``*.incomplete``, fsynced and renamed, so a reader never sees half a file.

Arrays in a clip file (README, "Retargeted clip"): ``theta`` (T, 58, 3) float32,
``root_translation`` (T, 3) float32, ``fps``, ``coverage`` (58,) bool, ``source_fps``,
``source_sha256``, ``source_path``, ``joint_map``, ``meta_json`` (JSON text).
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from mocagen.errors import InputFileError
from mocagen.files import atomic_path, sha256_file
from mocagen.motion.clip import RetargetedClip
from mocagen.retarget.maps import BUILTIN_MAPS, JointMap

_MAX_MEMBER_BYTES = 1 << 30


def file_sha256(path: str | os.PathLike[str]) -> str:
    try:
        return sha256_file(path)
    except OSError as exc:
        raise InputFileError(path, None, "a readable motion file", exc.strerror or str(exc)) from None


def save_clip(clip: RetargetedClip, path: str | os.PathLike[str]) -> Path:
    """Write ``clip`` atomically as .npz; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez(
            fh, theta=clip.theta.astype(np.float32), root_translation=clip.root_translation.astype(np.float32),
            fps=np.float64(clip.fps), coverage=clip.coverage.astype(bool), source_fps=np.float64(clip.source_fps),
            source_sha256=np.array(clip.source_sha256), source_path=np.array(clip.source_path),
            joint_map=np.array(clip.joint_map), meta_json=np.array(json.dumps(clip.meta, sort_keys=True, default=str)),
        )  # fmt: skip
    return path


def load_clip(path: str | os.PathLike[str]) -> RetargetedClip:
    """Read a clip written by ``save_clip``; InputFileError when it is damaged."""
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as zf:
            big = [i.filename for i in zf.infolist() if i.file_size > _MAX_MEMBER_BYTES]
            if big:
                raise InputFileError(path, big[0], "a member under 1 GiB", "larger")
        with np.load(path, allow_pickle=False) as npz:
            theta = np.asarray(npz["theta"], np.float32)
            clip = RetargetedClip(
                theta=theta, root_translation=np.asarray(npz["root_translation"], np.float32),
                fps=float(npz["fps"]), coverage=np.asarray(npz["coverage"], bool),
                source_path=str(npz["source_path"]), source_sha256=str(npz["source_sha256"]),
                source_fps=float(npz["source_fps"]), joint_map=str(npz["joint_map"]),
                meta=json.loads(str(npz["meta_json"])),
            )  # fmt: skip
    except InputFileError:
        raise
    except (zipfile.BadZipFile, KeyError, ValueError, OSError) as exc:
        raise InputFileError(path, None, "a retargeted clip .npz", f"{type(exc).__name__}: {exc}") from exc
    T = theta.shape[0]
    if theta.shape != (T, 58, 3) or clip.root_translation.shape != (T, 3) or clip.coverage.shape != (58,):
        raise InputFileError(path, "theta", "theta (T, 58, 3), root_translation (T, 3), coverage (58,)",
                             f"{theta.shape}, {clip.root_translation.shape}, {clip.coverage.shape}")  # fmt: skip
    return clip


def _map_key(joint_map: JointMap | str | os.PathLike[str] | None) -> str:
    if joint_map is None or str(joint_map) == "auto":
        return "auto"
    if isinstance(joint_map, JointMap):
        return f"{joint_map.name}:{joint_map.digest}"
    if str(joint_map) in BUILTIN_MAPS:
        return f"{joint_map}:{BUILTIN_MAPS[str(joint_map)].digest}"
    return "yaml:" + file_sha256(joint_map)


def cache_path(source_path: str | os.PathLike[str], template: Any, joint_map: Any = None,
               unit_scale: float | None = None, sha256: str | None = None) -> Path:  # fmt: skip
    """Where the retargeted clip of this (file, template, map, units) lives in the cache."""
    from mocagen.body.template import cache_dir
    from mocagen.retarget.transfer import TRANSFER_VERSION

    sha = sha256 or file_sha256(source_path)
    key = json.dumps([getattr(template, "content_hash", ""), _map_key(joint_map), unit_scale, TRANSFER_VERSION])
    return cache_dir() / "clips" / f"{sha[:20]}-{hashlib.sha256(key.encode()).hexdigest()[:16]}.npz"


def retarget_file(path: str | os.PathLike[str], template: Any, joint_map: Any = None,
                  unit_scale: float | None = None, use_cache: bool = True) -> RetargetedClip:  # fmt: skip
    """Read a motion file and retarget it, through the cache.

    joint_map: None / "auto" (detect), a built-in name, a YAML path or a JointMap.
    """
    from mocagen.motion import load_motion
    from mocagen.retarget.transfer import retarget_clip

    joint_map = None if joint_map is not None and str(joint_map) == "auto" else joint_map
    target = cache_path(path, template, joint_map, unit_scale) if use_cache else None
    if target is not None and target.exists():
        try:
            return load_clip(target)
        except InputFileError:
            target.unlink(missing_ok=True)  # damaged cache entry: rebuild it
    clip = retarget_clip(load_motion(path, unit_scale=unit_scale), template, joint_map)
    if target is not None:
        save_clip(clip, target)
    return clip
