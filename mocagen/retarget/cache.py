"""Retargeted clips on disk: the one clip file format (``save_clip`` / ``load_clip``)
and the one clip cache (``clip_key``, ``cache_path``, ``read_or_retarget``).

Clip file (docs/retarget.md, "Retargeted clip"): ``theta`` (T, 58, 3) float32, ``root_translation``
(T, 3) float32, ``fps``, and provenance ``coverage`` (58,) bool, ``source_fps``,
``source_sha256``, ``source_path``, ``joint_map``, ``meta_json`` (JSON text). Only the
first three are required, so a pre-retargeted ``.npz`` motion (an input format of its
own) is read by the same ``load_clip``.

Cache file: ``ROOT/<source sha256[:20]>-<key digest[:16]>.npz``, ROOT being
``$MOCAGEN_CACHE/clips`` (``retarget_file``) or a build's ``OUT/inputs/clips``. The key
(:class:`ClipKey`) covers everything that changes the clip: the source's sha256, the
joint map (``auto`` + every built-in table's digest, a built-in name + its digest, or a
YAML map's name + content digest), the unit override, ``TRANSFER_VERSION``, the
template's content hash and the motion readers' ``READER_VERSION``. Written to a unique ``*.incomplete`` file, fsynced and renamed,
so a reader never sees half a file; a cache file that cannot be read is a miss.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import os
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from mocagen.errors import InputFileError
from mocagen.files import atomic_path, sha256_file
from mocagen.motion import load_motion
from mocagen.motion.clip import RetargetedClip
from mocagen.retarget.maps import BUILTIN_MAPS, JointMap, get_map
from mocagen.retarget.transfer import retarget_clip

NUM_JOINTS = 58
MAX_FRAMES = 1_000_000
PRE_RETARGETED = "pre-retargeted"  # joint_map of a .npz input that records none
_MAX_MEMBER_BYTES = 1 << 30
_REQUIRED = ("theta", "root_translation", "fps")


class RetargetTarget(Protocol):
    """What retargeting needs of a body (``mocagen.body.template.Template`` has it)."""

    content_hash: str
    parents: np.ndarray

    def rest_joints(self, beta: np.ndarray | None) -> np.ndarray: ...


@dataclass(frozen=True)
class ClipKey:
    """Everything a retargeted clip depends on; ``digest`` names its cache file."""

    source_sha256: str
    joint_map: str  # "auto:<digest of the built-in tables>", "<name>:<table digest>"
    unit_scale: float | None
    transfer_version: str
    template_hash: str
    reader_version: str

    @property
    def digest(self) -> str:
        doc = [self.source_sha256, self.joint_map, self.unit_scale, self.transfer_version, self.template_hash,
               self.reader_version]
        return hashlib.sha256(json.dumps(doc).encode()).hexdigest()


def file_sha256(path: str | os.PathLike[str]) -> str:
    try:
        return sha256_file(path)
    except OSError as exc:
        raise InputFileError(path, None, "a readable motion file", exc.strerror or str(exc)) from None


def save_clip(clip: RetargetedClip, path: str | os.PathLike[str]) -> Path:
    """Write ``clip`` atomically as .npz (a unique temp file in the same folder, fsync,
    rename: concurrent writers of one entry never mix); returns the path."""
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
    """Read a clip file (``save_clip``'s, or a pre-retargeted ``.npz`` with only
    theta, root_translation, fps); InputFileError naming the file when it is malformed."""
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as zf:
            big = [i for i in zf.infolist() if i.file_size > _MAX_MEMBER_BYTES]
            if big:
                raise InputFileError(path, big[0].filename, "a member under 1 GiB", f"{big[0].file_size} bytes")
        with np.load(path, allow_pickle=False) as npz:
            missing = [k for k in _REQUIRED if k not in npz.files]
            if missing:
                raise InputFileError(path, None, "keys theta, root_translation, fps", f"missing {missing}")
            theta = np.asarray(npz["theta"], np.float32)
            fps = float(npz["fps"])
            n = theta.shape[0] if theta.ndim == 3 else -1
            clip = RetargetedClip(
                theta=theta, root_translation=np.asarray(npz["root_translation"], np.float32), fps=fps,
                coverage=np.asarray(npz["coverage"], bool) if "coverage" in npz.files else np.ones(NUM_JOINTS, bool),
                source_path=str(npz["source_path"]) if "source_path" in npz.files else str(path),
                source_sha256=str(npz["source_sha256"]) if "source_sha256" in npz.files else "",
                source_fps=float(npz["source_fps"]) if "source_fps" in npz.files else fps,
                joint_map=str(npz["joint_map"]) if "joint_map" in npz.files else "",
                meta=json.loads(str(npz["meta_json"])) if "meta_json" in npz.files else {},
            )  # fmt: skip
    except InputFileError:
        raise
    except (zipfile.BadZipFile, zlib.error, EOFError, KeyError, ValueError, TypeError, OSError) as exc:
        raise InputFileError(path, None, "a readable .npz clip", f"{type(exc).__name__}: {exc}") from exc
    _check_clip(path, clip, n)
    return clip


def _check_clip(path: Path, clip: RetargetedClip, n: int) -> None:
    if clip.theta.shape != (n, NUM_JOINTS, 3) or not 0 < n <= MAX_FRAMES:
        raise InputFileError(path, "theta", f"shape (T, {NUM_JOINTS}, 3) with 1 <= T <= {MAX_FRAMES}", clip.theta.shape)
    if clip.root_translation.shape != (n, 3):
        raise InputFileError(path, "root_translation", f"shape ({n}, 3)", clip.root_translation.shape)
    if clip.coverage.shape != (NUM_JOINTS,):
        raise InputFileError(path, "coverage", f"shape ({NUM_JOINTS},)", clip.coverage.shape)
    if not (np.isfinite(clip.theta).all() and np.isfinite(clip.root_translation).all()):
        raise InputFileError(path, None, "finite theta and root_translation", "NaN or inf values")
    if not 0 < clip.fps <= 1000:
        raise InputFileError(path, "fps", "0 < fps <= 1000", clip.fps)
    if not isinstance(clip.meta, dict):
        raise InputFileError(path, "meta_json", "a JSON object", type(clip.meta).__name__)


def map_key(joint_map: JointMap | str | os.PathLike[str] | None) -> str:
    """The joint-map part of a cache key: ``name:digest`` of the table (a YAML map is
    read to hash its content), or for detection ``auto:`` + the digest of every built-in
    table it may pick."""
    if joint_map is None or str(joint_map) == "auto":
        tables = json.dumps(sorted((m.name, m.digest) for m in BUILTIN_MAPS.values()))
        return "auto:" + hashlib.sha256(tables.encode()).hexdigest()[:16]
    jmap = get_map(joint_map if isinstance(joint_map, JointMap) else str(joint_map), [], str(joint_map))
    return f"{jmap.name}:{jmap.digest}"


def transfer_version() -> str:
    """``mocagen.retarget.transfer.TRANSFER_VERSION``, read when called (a test may bump
    it). Imported by name: the package rebinds the name ``transfer`` to the function."""
    return str(importlib.import_module("mocagen.retarget.transfer").TRANSFER_VERSION)


def reader_version() -> str:
    """``mocagen.motion.registry.READER_VERSION``, read when called (a test may bump it)."""
    return str(importlib.import_module("mocagen.motion.registry").READER_VERSION)


def clip_key(source_sha256: str, template_hash: str, joint_map: JointMap | str | os.PathLike[str] | None = None,
             unit_scale: float | None = None) -> ClipKey:  # fmt: skip
    """The cache key of (source file, joint map, unit override, transfer, template, readers)."""
    return ClipKey(source_sha256, map_key(joint_map), unit_scale, transfer_version(), template_hash, reader_version())


def default_cache_root() -> Path:
    """``$MOCAGEN_CACHE/clips`` (default ``~/.cache/mocagen/clips``)."""
    from mocagen.body.template import cache_dir

    return cache_dir() / "clips"


def cache_path(key: ClipKey, root: str | os.PathLike[str] | None = None) -> Path:
    """Where the clip of ``key`` lives under ``root`` (default :func:`default_cache_root`)."""
    base = Path(root) if root is not None else default_cache_root()
    return base / f"{key.source_sha256[:20]}-{key.digest[:16]}.npz"


def used_map(clip: RetargetedClip) -> str:
    """The joint map a clip was made with, as ``name:digest`` (``pre-retargeted`` for a
    ``.npz`` input that records none)."""
    if not clip.joint_map:
        return PRE_RETARGETED
    digest = clip.meta.get("map_digest")
    return f"{clip.joint_map}:{digest}" if digest else clip.joint_map


def read_or_retarget(path: str | os.PathLike[str], template: RetargetTarget, key: ClipKey, target: Path | None,
                     joint_map: JointMap | str | os.PathLike[str] | None = None) -> RetargetedClip:  # fmt: skip
    """The clip of ``path`` from cache file ``target`` (None: no cache), else read
    (``.npz``: pre-retargeted) or retargeted with ``joint_map`` (the one ``key`` was made
    from) and written to ``target``. A cache file that cannot be read is a miss: it is
    replaced, never an error."""
    if target is not None and target.exists():
        try:
            return load_clip(target)
        except InputFileError:
            target.unlink(missing_ok=True)
    if str(path).lower().endswith(".npz"):
        clip = load_clip(path)
        clip.source_sha256 = clip.source_sha256 or key.source_sha256
    else:
        spec: JointMap | str | None = None
        if joint_map is not None and str(joint_map) != "auto":
            spec = joint_map if isinstance(joint_map, JointMap) else str(joint_map)
        clip = retarget_clip(load_motion(path, unit_scale=key.unit_scale), template, spec)
    if target is not None:
        save_clip(clip, target)
    return clip


def retarget_file(path: str | os.PathLike[str], template: RetargetTarget,
                  joint_map: JointMap | str | os.PathLike[str] | None = None, unit_scale: float | None = None,
                  use_cache: bool = True) -> RetargetedClip:  # fmt: skip
    """Read a motion file and retarget it, through ``$MOCAGEN_CACHE/clips``.

    joint_map: None / "auto" (detect), a built-in name, a YAML path or a JointMap.
    """
    key = clip_key(file_sha256(path), template.content_hash, joint_map, unit_scale)
    return read_or_retarget(path, template, key, cache_path(key) if use_cache else None, joint_map)
