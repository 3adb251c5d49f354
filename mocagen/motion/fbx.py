"""FBX reader (Mixamo and other skeleton animations) through ufbx in a child process.

ufbx 0.0.5 reads the files exactly but its Python binding can segfault on free,
GC and exit, so it runs in ``python -m mocagen.motion._ufbx_child`` (see that
module's docstring); this module checks the file's magic bytes, runs the child
with a timeout and builds the SourceClip from the plain arrays it writes.

What is read: the largest tree of bone nodes (any name prefix; ``mixamorig:``,
``mixamorig5:`` ... are kept in ``joint_names``), the local transform of each bone
at rest and per frame as ufbx evaluates it (translation, PreRotation @ Lcl Rotation
@ PostRotation^-1 in the node's rotation order, pivots folded in), the animation
stack that has curves (ties: the longest), frames = round(duration * fps) + 1.
Non-bone ancestors of the skeleton root (a Blender "Armature" node, the scene
root) are folded into the root's rotation and translation. Bone scales are assumed
1 (all Mixamo files); other scales are reported in ``meta["warnings"]``.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import subprocess
import sys
import tempfile
from typing import Any

import numpy as np

from mocagen.errors import InputFileError
from mocagen.geometry.rotations import quaternion_to_matrix
from mocagen.motion.clip import SourceClip
from mocagen.motion.units import check_unit_scale

log = logging.getLogger(__name__)

CHILD_SCRIPT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "_ufbx_child.py")
DEFAULT_TIMEOUT_S = 120.0
_BINARY_MAGIC = b"Kaydara FBX Binary"
_KNOWN_MAGIC = {
    b"\x89PNG": "PNG image data",
    b"\xff\xd8\xff": "JPEG image data",
    b"PK\x03\x04": "a ZIP archive",
    b"\x1f\x8b": "gzip data",
    b"glTF": "a binary glTF file",
    b"HIERARCHY": "a BVH file",
}
_HINTS = {
    "Bad DEFLATE data": "a zlib-compressed array inside the file is damaged (corrupt or truncated copy); re-export or re-download it",
    "Truncated file": "the file ends early (incomplete download or copy)",
    "Failed to load": "ufbx could not parse the file's structure: it is damaged or not an FBX file",
}
_UP_AXES = {0: "x", 2: "y", 4: "z"}  # ufbx CoordinateAxis POSITIVE_X/Y/Z


def _check_magic(path: str, raw: bytes) -> None:
    """Raise unless ``raw`` looks like a binary or ASCII FBX file."""
    if not raw:
        raise InputFileError(path, None, "an FBX file", "an empty file (0 bytes)")
    if raw.startswith(_BINARY_MAGIC):
        return
    head = raw[:2048]
    if b"\x00" not in head and b"FBX" in head.upper():
        return  # ASCII FBX ("; FBX 7.4.0 project file", FBXHeaderExtension)
    for magic, what in _KNOWN_MAGIC.items():
        if raw.startswith(magic):
            found = what
            break
    else:
        found = f"no FBX header (file starts {raw[:16]!r})"
    raise InputFileError(path, "byte 0", "an FBX file ('Kaydara FBX Binary' header or ASCII FBX)", found)


def _run_child(path: str, out: str, timeout_s: float, oracle_frames: list[int] | str | None) -> None:
    cmd = [sys.executable, CHILD_SCRIPT, os.path.abspath(path), out]
    if oracle_frames:
        cmd.append(oracle_frames if isinstance(oracle_frames, str) else ",".join(str(int(f)) for f in oracle_frames))
    try:
        proc = subprocess.run(cmd, capture_output=True, timeout=timeout_s, check=False)
    except subprocess.TimeoutExpired:
        raise InputFileError(path, None, f"ufbx to read the file within {timeout_s:g} s", "no result (timed out)") from None
    if proc.returncode == 0 and os.path.exists(out):
        return
    stderr = proc.stderr.decode("utf-8", "replace")
    for line in stderr.splitlines():
        if line.startswith("MOCAGEN_UFBX_ERROR "):
            err = json.loads(line.split(" ", 1)[1])
            msg = err.get("message", "")
            if err.get("kind") == "import":
                from mocagen.errors import DependencyError

                raise DependencyError(f"reading FBX needs the Python package 'ufbx' ({msg}); pip install ufbx")
            expected = "a skeleton animation" if err.get("kind") == "content" else "an FBX file ufbx can read"
            found = f"ufbx {err.get('kind')}: {msg}" if err.get("kind") != "content" else msg
            raise InputFileError(path, None, expected, found, _HINTS.get(msg))
    if proc.returncode < 0:
        found = f"the ufbx reader crashed (signal {-proc.returncode})"
    else:
        found = f"the ufbx reader exited with status {proc.returncode} and no result"
    tail = stderr.strip().splitlines()[-1:] or [""]
    raise InputFileError(path, None, "an FBX file ufbx can read", found, tail[0][:200] or None)


def _quat_xyzw_to_matrix(q: np.ndarray) -> np.ndarray:
    """(..., 4) ufbx (x, y, z, w) -> (..., 3, 3)."""
    return quaternion_to_matrix(q[..., [3, 0, 1, 2]])


def _compose_chain(t: np.ndarray, q: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Compose transforms (..., A, 3|4) top first into (..., 3, 3) R, (..., 3) t and a
    uniform scale (...,) (mean of the scale axes)."""
    rot = np.broadcast_to(np.eye(3), t.shape[:-2] + (3, 3)).copy()
    pos = np.zeros(t.shape[:-2] + (3,))
    scale = np.ones(t.shape[:-2])
    mats = _quat_xyzw_to_matrix(q)
    for a in range(t.shape[-2]):
        pos = pos + scale[..., None] * np.einsum("...ij,...j->...i", rot, t[..., a, :])
        rot = rot @ mats[..., a, :, :]
        scale = scale * s[..., a, :].mean(axis=-1)
    return rot, pos, scale


_INHERIT = ["NORMAL", "IGNORE_PARENT_SCALE", "COMPONENTWISE_SCALE"]
_ORDERS = ["XYZ", "XZY", "YZX", "YXZ", "ZXY", "ZYX", "SPHERIC"]


def _name(table: list[str], k: int) -> str:
    return table[k] if 0 <= k < len(table) else str(k)


def _ancestors(d: Any, num_frames: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray, float]]:
    """Per-frame (R (T,3,3), t (T,3), scale (T,)) of the non-bone ancestors and their rest."""
    rest_r, rest_p, rest_s = _compose_chain(d["anc_rest_t"], d["anc_rest_q"], d["anc_rest_s"])
    if "anc_t" in d:
        rot, pos, scale = _compose_chain(d["anc_t"], d["anc_q"], d["anc_s"])
    else:
        rot = np.broadcast_to(rest_r, (num_frames, 3, 3))
        pos = np.broadcast_to(rest_p, (num_frames, 3))
        scale = np.full(num_frames, float(rest_s))
    return rot, pos, scale, (rest_r, rest_p, float(rest_s))


def _clip_from_arrays(path: str, raw: bytes, d: Any, unit_scale: float | None) -> SourceClip:
    """Build the SourceClip from the child's arrays ``d`` (file units, xyzw quats)."""
    info = json.loads(str(d["info"]))
    warnings: list[str] = []
    for key in ("rest_t", "rest_q", "anim_t", "anim_q", "anc_rest_t", "anc_rest_q"):
        bad = np.argwhere(~np.isfinite(d[key]).all(axis=-1))
        if len(bad):
            where = f"frame {bad[0][0]}, " if d[key].ndim == 3 else ""
            joint = d["names"][bad[0][-1]] if not key.startswith("anc") else "a skeleton parent"
            raise InputFileError(path, f"{where}{joint}", "finite bone transforms", f"NaN or infinity in {key}")
    if unit_scale is None:
        unit_scale = float(info["unit_meters"])
        if not (np.isfinite(unit_scale) and unit_scale > 0):
            raise InputFileError(path, "GlobalSettings", "UnitScaleFactor > 0", info["unit_meters"])
        units = f"file: unit_meters {unit_scale:g}"
    else:
        units = "given"
    anim_t, anim_q = d["anim_t"], d["anim_q"]
    num_frames = anim_t.shape[0]
    anc_r, anc_p, anc_s, (rest_ar, rest_ap, rest_as) = _ancestors(d, num_frames)
    if np.ptp(anc_s) > 1e-9 or abs(anc_s[0] - rest_as) > 1e-9:
        warnings.append(f"skeleton parent scale varies ({anc_s.min():g}..{anc_s.max():g}); using frame 0")
    length = unit_scale * float(anc_s[0])
    rotations = _quat_xyzw_to_matrix(anim_q)
    rotations[:, 0] = anc_r @ rotations[:, 0]
    root = (anc_p + anc_s[:, None] * np.einsum("tij,tj->ti", anc_r, anim_t[:, 0])) * unit_scale
    rest_rot = _quat_xyzw_to_matrix(d["rest_q"])
    rest_rot[0] = rest_ar @ rest_rot[0]
    offsets = d["rest_t"] * length
    offsets[0] = (rest_ap + rest_as * rest_ar @ d["rest_t"][0]) * unit_scale
    local_t = anim_t * length
    local_t[:, 0] = root
    moving = num_frames > 0 and np.abs(local_t[:, 1:] - offsets[1:]).max(initial=0.0) > 1e-7
    max_scale_dev = max(np.abs(d["anim_s"] - 1).max(initial=0.0), np.abs(d["rest_s"] - 1).max(initial=0.0))
    if max_scale_dev > 1e-4:
        warnings.append(f"bone scales up to {1 + max_scale_dev:g} ignored (expected 1)")
    up = _UP_AXES.get(int(info["up"]))
    if up is None:
        warnings.append(f"file up axis code {info['up']} not +X/+Y/+Z; assuming y")
    for w in warnings:
        log.warning("%s: %s", path, w)
    meta: dict[str, Any] = {
        "format": "fbx",
        "stack": info["stack"],
        "stacks": info["stacks"],
        "units": units,
        "file_unit_meters": info["unit_meters"],
        "rotation_orders": [_name(_ORDERS, int(k)) for k in d["rotation_order"]],
        "inherit_modes": [_name(_INHERIT, int(k)) for k in d["inherit_mode"]],
        "skeleton_parents": info["ancestors"],
        "meshes": info["meshes"],
        "skinned": info["skin_deformers"] > 0,
        "warnings": warnings,
    }
    if "oracle_world" in d:
        meta["ufbx_world_frames"] = d["oracle_frames"]
        meta["ufbx_world"] = d["oracle_world"]  # (F, J, 4, 4) file units, from evaluate_scene
    return SourceClip(
        path=path, sha256=hashlib.sha256(raw).hexdigest(), joint_names=[str(n) for n in d["names"]],
        parents=d["parents"].astype(np.int64), offsets=offsets, rest_rotations=rest_rot,
        rotations=rotations, root_translation=root, fps=float(info["fps"]), up_axis=up or "y",
        unit_scale=unit_scale, local_translations=local_t if moving else None, meta=meta,
    )  # fmt: skip


def load_fbx(
    path: str | os.PathLike[str],
    unit_scale: float | None = None,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    oracle_frames: list[int] | str | None = None,
) -> SourceClip:
    """Read an FBX skeleton animation into a SourceClip (lengths in metres).

    ``unit_scale`` (metres per file unit) overrides the file's unit setting.
    ``oracle_frames`` (indices, negative from the end, out of range skipped; or a
    spec string of indices and slices such as ``"0::4,-1"``) also stores
    ufbx's own ``evaluate_scene`` world matrices of those frames in
    ``meta["ufbx_world"]`` (F, J, 4, 4), file units, frames in
    ``meta["ufbx_world_frames"]`` (for tests). Raises InputFileError for any bad file.
    """
    path = os.fspath(path)
    unit_scale = check_unit_scale(unit_scale)
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
    except OSError as exc:
        raise InputFileError(path, None, "a readable FBX file", exc.strerror or str(exc)) from None
    _check_magic(path, raw)
    with tempfile.TemporaryDirectory(prefix="mocagen-ufbx-") as tmp:
        out = os.path.join(tmp, "clip.npz")
        _run_child(path, out, timeout_s, oracle_frames)
        try:
            with np.load(out, allow_pickle=False) as npz:
                arrays = {k: npz[k] for k in npz.files}
        except (OSError, ValueError) as exc:
            raise InputFileError(path, None, "a result from the ufbx reader", f"unreadable output ({exc})") from None
    return _clip_from_arrays(path, raw, arrays, unit_scale)
