"""FBX reader (placeholder until the ufbx child-process reader lands)."""

from __future__ import annotations

import os

from mocagen.errors import InputFileError
from mocagen.motion.clip import SourceClip


def load_fbx(path: str | os.PathLike[str], unit_scale: float | None = None) -> SourceClip:
    raise InputFileError(path, None, "an FBX reader", "not implemented yet")
