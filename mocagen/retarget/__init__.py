"""Retargeting onto the 58-joint template: joint maps (``maps``), the rest-pose-aware
transfer (``transfer``, ``plan``, ``solve``), foot contacts (``contact``), the error
table (``check``) and the clip file format + its one cache (``cache``). See docs/retarget.md.

Importing this package pulls in numpy only (no GL, no torch).
"""

from mocagen.retarget.cache import ClipKey, clip_key, load_clip, retarget_file, save_clip
from mocagen.retarget.maps import BUILTIN_MAPS, JointMap, detect_map, get_map, load_map
from mocagen.retarget.transfer import TARGET_FPS, Transfer, retarget_clip, transfer

__all__ = [
    "BUILTIN_MAPS", "TARGET_FPS", "ClipKey", "JointMap", "Transfer", "clip_key", "detect_map",
    "get_map", "load_clip", "load_map", "retarget_clip", "retarget_file", "save_clip", "transfer",
]  # fmt: skip
