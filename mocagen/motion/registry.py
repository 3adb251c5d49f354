"""Motion readers registered by file suffix; ``load_motion`` dispatches on it."""

from __future__ import annotations

import os
import re
from collections.abc import Callable
from pathlib import Path

from mocagen.errors import InputFileError
from mocagen.files import not_a_file
from mocagen.motion import bvh, fbx
from mocagen.motion.clip import SourceClip

Loader = Callable[..., SourceClip]

# Bump when any reader gives another SourceClip for the same file (a parser fix, a unit or
# axis rule): retargeted-clip caches and plans keyed on it are then rebuilt, not reused.
READER_VERSION = 1

# suffix (lower case) -> loader(path, unit_scale=None) -> SourceClip
LOADERS: dict[str, Loader] = {
    ".bvh": bvh.load_bvh,
    ".fbx": fbx.load_fbx,
}

_PREFIX_RE = re.compile(r"^(?:.*:|mixamorig\d*_)")


def load_motion(path: str | os.PathLike[str], unit_scale: float | None = None) -> SourceClip:
    """Read a motion file into a SourceClip, lengths in metres.

    Args:
        path: a file whose suffix is one of LOADERS (case-insensitive).
        unit_scale: metres per file unit; None infers it (BVH: body height,
            FBX: the file's unit setting).

    Raises:
        InputFileError: missing file, unknown suffix, or a malformed file.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    loader = LOADERS.get(suffix)
    if loader is None:
        choices = ", ".join(sorted(LOADERS))
        raise InputFileError(p, None, f"a motion file with suffix {choices}", f"suffix {p.suffix or '(none)'!r}")
    if not p.is_file():
        raise InputFileError(p, None, "an existing motion file", not_a_file(p))
    return loader(p, unit_scale=unit_scale)


def strip_prefix(name: str) -> str:
    """Joint name without a namespace (``mixamorig5:Hips`` -> ``Hips``, anything up to
    the last ':') or a ``mixamorig_``/``mixamorig1_`` prefix."""
    return _PREFIX_RE.sub("", name)
