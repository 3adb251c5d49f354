"""Which frames of a clip a build renders: every ``stride``-th, at most ``max_frames``
(the recipe's ``sampling.frame_stride`` and ``sampling.max_frames``)."""

from __future__ import annotations

import numpy as np


def frame_indices(num_frames: int, stride: int, max_frames: int | None = None) -> np.ndarray:
    """(K,) int64 indices into a clip of ``num_frames`` frames: 0, stride, 2 * stride, ...,
    the first ``max_frames`` of them (all when None)."""
    idx = np.arange(0, num_frames, stride)
    return idx if max_frames is None else idx[:max_frames]
