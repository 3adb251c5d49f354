"""Motion ingest: one reader per file format (``bvh``, ``fbx``), registered by suffix
in ``registry.LOADERS``. ``load_motion(path)`` returns a :class:`SourceClip`."""

from mocagen.motion.clip import RetargetedClip, SourceClip
from mocagen.motion.kinematics import clip_world_positions, forward_kinematics
from mocagen.motion.registry import LOADERS, load_motion, strip_prefix

__all__ = [
    "LOADERS",
    "RetargetedClip",
    "SourceClip",
    "clip_world_positions",
    "forward_kinematics",
    "load_motion",
    "strip_prefix",
]
