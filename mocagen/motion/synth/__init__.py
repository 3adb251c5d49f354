"""Generated motion: procedural clips on one 25-joint skeleton, written as BVH so they go
through the same reader and retargeter as user files.

* ``builtin``: the eight demo clips (``mocagen motions synth``, ``builtin:synth`` in a recipe);
* ``writer``: N distinct clips from a seed (``mocagen motions synth --n N --seed S``,
  ``builtin:synth:N:SEED``), clip ``i`` of seed ``S`` drawn from ``(S, i)`` alone;
* ``activities``: what a generated clip does (walk, run, squat, jump, kick, ...);
* ``feet``: foot planting and the two-bone leg IK;
* ``gestures``: the upper-body style and gestures;
* ``pose``: joint angle conventions, human joint limits, pose layers;
* ``curves``: the smooth time curves they blend with;
* ``skeleton``: the joints, their rest positions and groups.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

# public name -> its module; loaded on first use, so the built-in clips need no scipy.spatial
_HOMES = {"CLIPS": "builtin", "synth_clip": "builtin", "write_synth_clips": "builtin", "KINDS": "activities",
          "GENERATOR_VERSION": "writer", "clip_name": "writer", "generate_clip": "writer", "write_clip": "writer",
          "write_generated": "writer"}
__all__ = ["CLIPS", "GENERATOR_VERSION", "KINDS", "clip_name", "generate_clip", "synth_clip", "write_clip",
           "write_generated", "write_synth_clips"]

if TYPE_CHECKING:
    from mocagen.motion.synth.activities import KINDS
    from mocagen.motion.synth.builtin import CLIPS, synth_clip, write_synth_clips
    from mocagen.motion.synth.writer import (
        GENERATOR_VERSION,
        clip_name,
        generate_clip,
        write_clip,
        write_generated,
    )


def __getattr__(name: str) -> Any:
    if name not in _HOMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(import_module(f"{__name__}.{_HOMES[name]}"), name)
