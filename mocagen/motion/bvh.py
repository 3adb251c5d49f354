"""BVH reader: a small token parser for HIERARCHY and one vectorized numpy pass over
the MOTION block (a 2,752-frame CMU file parses in tens of milliseconds).

Policies (docs/motion.md, "BVH reader"):
- Each joint may have any subset of the six channels, in any order; rotation
  channels ``Zrotation Xrotation Yrotation`` mean ``R = Rz @ Rx @ Ry``; orders may
  differ between joints. Position channels REPLACE the OFFSET (Bandai files put
  6 channels on every joint); missing position components keep the OFFSET's.
- Frame count: more data rows than ``Frames:`` declares -> all complete rows are
  used and a warning naming the file and both numbers is logged (and kept in
  ``meta["warnings"]``). Fewer rows than declared -> InputFileError (truncated).
- Every data row must hold exactly one value per channel, all finite numbers within
  ±MAX_VALUE (as every OFFSET value).
"""

from __future__ import annotations

import io
import logging
import os
import re
import warnings
from dataclasses import dataclass, field

import numpy as np

from mocagen.errors import InputFileError
from mocagen.geometry.rotations import euler_to_matrix
from mocagen.motion.clip import SourceClip, check_clip_length
from mocagen.motion.kinematics import end_site_positions, forward_kinematics
from mocagen.motion.units import (
    check_unit_scale,
    infer_unit_scale,
    plausible_height,
    vertical_extent,
)

log = logging.getLogger(__name__)

_CHANNELS = {f"{a}{k}": (a, k) for a in "XYZ" for k in ("position", "rotation")}
_CHANNEL_KEYS = {name.lower(): name for name in _CHANNELS}
_MOTION_RE = re.compile(r"^[ \t]*MOTION[ \t]*\r?$", re.MULTILINE)
_FRAMES_RE = re.compile(r"^\s*Frames\s*:\s*(\S*)\s*$", re.IGNORECASE)
_FRAME_TIME_RE = re.compile(r"^\s*Frame\s+Time\s*:\s*(\S*)\s*$", re.IGNORECASE)
_UNIT_SAMPLE_FRAMES = 64
# Largest magnitude of an OFFSET or MOTION value (file units, degrees): 100 km in centimetres,
# so that lengths in metres and their products stay far from float overflow downstream.
MAX_VALUE = 1e7


@dataclass
class _Joint:
    name: str
    parent: int
    line: int
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    channels: list[str] = field(default_factory=list)


@dataclass
class _Hierarchy:
    joints: list[_Joint]
    site_parents: list[int]
    site_offsets: list[np.ndarray]


class _Tokens:
    """Whitespace tokens of the HIERARCHY text with their 1-based line numbers."""

    def __init__(self, path: str, text: str) -> None:
        self.path = path
        self.items = [(tok, n) for n, line in enumerate(text.split("\n"), 1) for tok in line.split()]
        self.pos = 0
        self.last_line = max(1, text.count("\n") + 1)

    def next(self, expected: str) -> tuple[str, int]:
        if self.pos >= len(self.items):
            raise InputFileError(self.path, self.last_line, expected, "end of HIERARCHY (file truncated?)")
        item = self.items[self.pos]
        self.pos += 1
        return item

    def expect(self, word: str) -> int:
        tok, line = self.next(f"'{word}'")
        if tok.upper() != word.upper():
            raise InputFileError(self.path, line, f"'{word}'", f"{_show(tok)}")
        return line

    def number(self, what: str) -> float:
        tok, line = self.next(what)
        try:
            value = float(tok)
        except ValueError:
            raise InputFileError(self.path, line, what, _show(tok)) from None
        if not np.isfinite(value):
            raise InputFileError(self.path, line, f"{what} (finite)", _show(tok))
        if abs(value) > MAX_VALUE:
            raise InputFileError(self.path, line, f"{what} within ±{MAX_VALUE:g}", _show(tok))
        return value


def _show(tok: str) -> str:
    return repr(tok if len(tok) <= 40 else tok[:40] + "...")


def _parse_channels(tokens: _Tokens, joint: _Joint) -> None:
    tok, line = tokens.next("a channel count")
    if not tok.isdigit() or int(tok) > 6:
        raise InputFileError(tokens.path, line, f"a channel count 0..6 for joint '{joint.name}'", _show(tok))
    for _ in range(int(tok)):
        name, cline = tokens.next("a channel name")
        key = _CHANNEL_KEYS.get(name.lower())
        if key is None:
            raise InputFileError(tokens.path, cline, "a channel name like 'Xposition' or 'Zrotation'", _show(name))
        if key in joint.channels:
            raise InputFileError(tokens.path, cline, f"each channel once per joint ('{joint.name}')", f"{key} twice")
        joint.channels.append(key)


def _parse_hierarchy(path: str, text: str) -> _Hierarchy:
    """Parse HIERARCHY ... (up to MOTION) into joints in file (depth-first) order."""
    tokens = _Tokens(path, text)
    tokens.expect("HIERARCHY")
    joints: list[_Joint] = []
    sites: tuple[list[int], list[np.ndarray]] = ([], [])
    tok, line = tokens.next("'ROOT'")
    if tok.upper() != "ROOT":
        raise InputFileError(path, line, "'ROOT'", _show(tok))
    stack: list[int] = []  # open joints; -2 marks an open End Site
    _open_joint(tokens, joints, stack, parent=-1)
    while stack:
        tok, line = tokens.next("'OFFSET', 'CHANNELS', 'JOINT', 'End Site' or '}'")
        word = tok.upper()
        if word == "}":
            stack.pop()
        elif stack[-1] == -2:
            if word != "OFFSET":
                raise InputFileError(path, line, "'OFFSET' or '}' in End Site", _show(tok))
            sites[0].append(stack[-2])
            sites[1].append(np.array([tokens.number("an OFFSET value") for _ in range(3)]))
        elif word == "OFFSET":
            joints[stack[-1]].offset = np.array([tokens.number("an OFFSET value") for _ in range(3)])
        elif word == "CHANNELS":
            _parse_channels(tokens, joints[stack[-1]])
        elif word == "JOINT":
            _open_joint(tokens, joints, stack, parent=stack[-1])
        elif word == "END":
            tokens.expect("Site")
            tokens.expect("{")
            stack.append(-2)
        else:
            raise InputFileError(path, line, "'OFFSET', 'CHANNELS', 'JOINT', 'End Site' or '}'", _show(tok))
    if tokens.pos < len(tokens.items):
        tok, line = tokens.items[tokens.pos]
        hint = "files with several ROOT skeletons are not supported" if tok.upper() == "ROOT" else None
        raise InputFileError(path, line, "'MOTION' after the ROOT's closing '}'", _show(tok), hint)
    return _Hierarchy(joints, sites[0], sites[1])


def _open_joint(tokens: _Tokens, joints: list[_Joint], stack: list[int], parent: int) -> None:
    name, line = tokens.next("a joint name")
    if name == "{":
        raise InputFileError(tokens.path, line, "a joint name", "'{'")
    while tokens.pos < len(tokens.items) and tokens.items[tokens.pos][1] == line and tokens.items[tokens.pos][0] != "{":
        name += " " + tokens.items[tokens.pos][0]  # a name with spaces: the rest of the line
        tokens.pos += 1
    tokens.expect("{")
    joints.append(_Joint(name=name, parent=parent, line=line))
    stack.append(len(joints) - 1)


def _header_value(path: str, lines: list[str], idx: int, line0: int, regex: re.Pattern[str], what: str) -> tuple[str, int]:
    """Find the next non-blank line from ``idx`` matching ``regex``; return (value, next idx)."""
    while idx < len(lines) and not lines[idx].strip():
        idx += 1
    if idx >= len(lines):
        raise InputFileError(path, line0 + idx, f"a '{what}' line", "end of file")
    match = regex.match(lines[idx])
    if match is None:
        raise InputFileError(path, line0 + idx, f"a '{what} ...' line", _show(lines[idx].strip()))
    return match.group(1), idx + 1


def _parse_motion(path: str, text: str, line0: int, num_channels: int) -> tuple[np.ndarray, float, int, int]:
    """Parse the text after the MOTION line (whose line number is ``line0 - 1``).

    Returns (data (T, C) float64, frame_time, declared frame count, line of 'Frames:').
    """
    lines = text.split("\n")
    frames_tok, idx = _header_value(path, lines, 0, line0, _FRAMES_RE, "Frames:")
    frames_line = line0 + idx - 1
    if not frames_tok.isdigit():
        raise InputFileError(path, frames_line, "'Frames: N' with N a whole number", _show(frames_tok))
    time_tok, idx = _header_value(path, lines, idx, line0, _FRAME_TIME_RE, "Frame Time:")
    try:
        frame_time = float(time_tok)
    except ValueError:
        frame_time = float("nan")
    if not (np.isfinite(frame_time) and frame_time > 0):
        raise InputFileError(path, line0 + idx - 1, "'Frame Time: SECONDS' > 0", _show(time_tok))
    data = _parse_rows(path, lines[idx:], line0 + idx, num_channels)
    return data, frame_time, int(frames_tok), frames_line


def _parse_rows(path: str, lines: list[str], first_line: int, num_channels: int) -> np.ndarray:
    """Data rows -> (T, C) float64. Fast path: numpy's C ``loadtxt``; on any problem
    the slow path below finds the first bad line and raises."""
    block = "\n".join(lines)
    if block.strip():
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                data = np.loadtxt(io.StringIO(block), dtype=np.float64, ndmin=2, comments=None)
            if data.shape[1] == num_channels and np.isfinite(data).all() and np.abs(data).max() <= MAX_VALUE:
                return data
        except ValueError:
            pass
    rows = [(first_line + k, ln.split()) for k, ln in enumerate(lines)]
    rows = [(n, toks) for n, toks in rows if toks]
    for n, toks in rows:
        if len(toks) != num_channels:
            raise InputFileError(path, n, f"{num_channels} values (one per channel)", f"{len(toks)} values")
    flat = [tok for _, toks in rows for tok in toks]
    try:
        data = np.array(flat, dtype=np.float64).reshape(len(rows), num_channels)
    except ValueError:
        _raise_bad_value(path, rows)
        raise  # pragma: no cover - _raise_bad_value always raises
    bad = ~np.isfinite(data)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise InputFileError(path, rows[r][0], f"finite numbers (value {c + 1})", _show(rows[r][1][c]))
    big = np.abs(data) > MAX_VALUE
    if big.any():
        r, c = np.argwhere(big)[0]
        raise InputFileError(path, rows[r][0], f"numbers within ±{MAX_VALUE:g} (frame {r + 1}, value {c + 1})",
                             _show(rows[r][1][c]))  # fmt: skip
    return data


def _raise_bad_value(path: str, rows: list[tuple[int, list[str]]]) -> None:
    for n, toks in rows:
        for c, tok in enumerate(toks):
            try:
                float(tok)
            except ValueError:
                raise InputFileError(path, n, f"a number (value {c + 1})", _show(tok)) from None
    raise InputFileError(path, None, "numeric MOTION data", "values numpy cannot parse")


def _decode(path: str, raw: bytes) -> str:
    if not raw.strip():
        raise InputFileError(path, None, "a BVH file starting with 'HIERARCHY'", f"an empty file ({len(raw)} bytes)")
    if b"\x00" in raw[:4096]:
        raise InputFileError(path, 1, "a BVH text file", f"binary data starting {raw[:8]!r}")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


def _frame_rate(frame_time: float) -> float:
    """1 / frame_time, rounded to a whole number when within 0.1% (".0083333" -> 120)."""
    fps = 1.0 / frame_time
    rounded = round(fps)
    return float(rounded) if rounded > 0 and abs(fps - rounded) <= 1e-3 * fps else fps


def _channel_arrays(joints: list[_Joint], data: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
    """Per-joint local rotations (T, J, 3, 3) and translations (T, J, 3) from the
    channel columns of ``data`` (T, C); the bool says whether a non-root joint has
    position channels."""
    num_frames, num_joints = data.shape[0], len(joints)
    groups: dict[str, tuple[list[int], list[list[int]]]] = {}
    translations = np.broadcast_to(np.stack([j.offset for j in joints]), (num_frames, num_joints, 3)).copy()
    moving_child = False
    col = 0
    for j, joint in enumerate(joints):
        order, rot_cols = "", []
        for channel in joint.channels:
            axis, kind = _CHANNELS[channel]
            if kind == "rotation":
                order += axis
                rot_cols.append(col)
            else:
                translations[:, j, "XYZ".index(axis)] = data[:, col]
                moving_child = moving_child or j > 0
            col += 1
        if order:
            groups.setdefault(order, ([], []))
            groups[order][0].append(j)
            groups[order][1].append(rot_cols)
    rotations = np.broadcast_to(np.eye(3), (num_frames, num_joints, 3, 3)).copy()
    for order, (idx, cols) in groups.items():
        rotations[:, idx] = euler_to_matrix(data[:, np.array(cols)], order)
    return rotations, translations, moving_child


def _choose_scale(path: str, clip: SourceClip, hierarchy: _Hierarchy, unit_scale: float | None) -> tuple[float, str]:
    """metres per file unit: ``unit_scale`` if given, else inferred from body height."""
    if unit_scale is not None:
        return unit_scale, "given"
    step = max(1, clip.num_frames // _UNIT_SAMPLE_FRAMES)
    sel = slice(None, None, step)
    local_t = None if clip.local_translations is None else clip.local_translations[sel]
    world_r, world_p = forward_kinematics(clip.parents, clip.rotations[sel], clip.root_translation[sel], clip.offsets, local_t)
    sites = end_site_positions(world_r, world_p, np.array(hierarchy.site_parents, dtype=np.int64),
                               np.array(hierarchy.site_offsets).reshape(-1, 3))  # fmt: skip
    height = vertical_extent(np.concatenate([world_p, sites], axis=1))
    scale, name = infer_unit_scale(height)
    source = f"inferred: {name} (body height {height:.4g} file units)"
    if not plausible_height(height * scale):
        log.warning("%s: %s gives a body height of %.3g m; pass unit_scale if that is wrong", path, source, height * scale)
    return scale, source


def parse_bvh(path: str | os.PathLike[str], raw: bytes, unit_scale: float | None = None) -> SourceClip:
    """Parse BVH bytes ``raw`` (read from ``path``, used in messages) into a SourceClip.

    ``unit_scale`` is metres per file unit; None infers it from the body height.
    """
    import hashlib

    path = os.fspath(path)
    unit_scale = check_unit_scale(unit_scale)
    text = _decode(path, raw)
    match = _MOTION_RE.search(text)
    if match is None:
        _parse_hierarchy(path, text)  # reports a broken hierarchy first
        raise InputFileError(path, text.count("\n") + 1, "a 'MOTION' line after HIERARCHY", "end of file")
    hierarchy = _parse_hierarchy(path, text[: match.start()])
    joints = hierarchy.joints
    num_channels = sum(len(j.channels) for j in joints)
    if num_channels == 0:
        raise InputFileError(path, joints[0].line, "at least one CHANNELS entry", "no channels in HIERARCHY")
    line0 = text.count("\n", 0, match.end()) + 2
    rest = text[match.end():]
    rest = rest[1:] if rest.startswith("\n") else rest
    data, frame_time, declared, frames_line = _parse_motion(path, rest, line0, num_channels)
    notes = _check_frame_count(path, frames_line, declared, data.shape[0])
    check_clip_length(path, data.shape[0], _frame_rate(frame_time), frames_line + 1)  # the 'Frame Time:' line
    rotations, translations, moving_child = _channel_arrays(joints, data)
    clip = SourceClip(
        path=path,
        sha256=hashlib.sha256(raw).hexdigest(),
        joint_names=[j.name for j in joints],
        parents=np.array([j.parent for j in joints], dtype=np.int64),
        offsets=np.stack([j.offset for j in joints]),
        rest_rotations=np.broadcast_to(np.eye(3), (len(joints), 3, 3)).copy(),
        rotations=rotations,
        root_translation=translations[:, 0].copy(),
        fps=_frame_rate(frame_time),
        up_axis="y",
        local_translations=translations if moving_child else None,
    )
    scale, units_source = _choose_scale(path, clip, hierarchy, unit_scale)
    _apply_scale(clip, scale)
    clip.meta = {
        "format": "bvh",
        "frame_time": frame_time,
        "declared_frames": declared,
        "rotation_orders": ["".join(_CHANNELS[c][0] for c in j.channels if c.endswith("rotation")) for j in joints],
        "channels": [list(j.channels) for j in joints],
        "end_site_parents": np.array(hierarchy.site_parents, dtype=np.int64),
        "end_site_offsets": np.array(hierarchy.site_offsets).reshape(-1, 3) * scale,
        "units": units_source,
        "warnings": notes,
    }
    return clip


def _check_frame_count(path: str, frames_line: int, declared: int, found: int) -> list[str]:
    if found == 0:
        raise InputFileError(path, frames_line, "at least one frame row after 'Frame Time:'", "no data rows")
    if found < declared:
        raise InputFileError(path, frames_line, f"{declared} frame rows ('Frames: {declared}')",
                             f"{found} complete rows", "the file looks truncated")  # fmt: skip
    if found > declared:
        msg = f"{path}:{frames_line}: 'Frames: {declared}' but {found} data rows; using all {found}"
        log.warning(msg)
        return [msg]
    return []


def _apply_scale(clip: SourceClip, scale: float) -> None:
    clip.unit_scale = scale
    clip.offsets = clip.offsets * scale
    clip.root_translation = clip.root_translation * scale
    if clip.local_translations is not None:
        clip.local_translations = clip.local_translations * scale


def load_bvh(path: str | os.PathLike[str], unit_scale: float | None = None) -> SourceClip:
    """Read a BVH file into a SourceClip (lengths in metres; see module docstring)."""
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
    except OSError as exc:
        raise InputFileError(path, None, "a readable BVH file", exc.strerror or str(exc)) from None
    return parse_bvh(path, raw, unit_scale)
