"""Part masks derived from the DensePose part index I (1..24, 0 background).

Schemes (label 0 is always background):

* ``fine``: the 24 DensePose parts themselves.
* ``coarse``: the 14 parts of DensePose-COCO ``dp_masks``, in that order:
  1 torso, 2 right hand, 3 left hand, 4 left foot, 5 right foot, 6 upper leg right,
  7 upper leg left, 8 lower leg right, 9 lower leg left, 10 upper arm left,
  11 upper arm right, 12 lower arm left, 13 lower arm right, 14 head.
* ``up6``: 6 parts in the style of UP-3D's coarse segmentation: 1 head, 2 torso,
  3 left arm (upper + lower arm + hand), 4 right arm, 5 left leg (upper + lower leg +
  foot), 6 right leg. "Left" is the person's left.

Horizontal flips: ``flip_iuv`` mirrors an IUV image and swaps left/right parts
(DensePose POINT_LABEL_SYMMETRIES) with the atlas's U, V rules (mocagen.body.atlas).
"""

from __future__ import annotations

import numpy as np

from mocagen.errors import RenderError

# fine part (index 0..24) -> label of each scheme
_COARSE = [0, 1, 1, 2, 3, 4, 5, 6, 7, 6, 7, 8, 9, 8, 9, 10, 11, 10, 11, 12, 13, 12, 13, 14, 14]
_UP6 = [0, 2, 2, 4, 3, 5, 6, 6, 5, 6, 5, 6, 5, 6, 5, 3, 4, 3, 4, 3, 4, 3, 4, 1, 1]
SCHEMES: dict[str, np.ndarray] = {
    "fine": np.arange(25, dtype=np.uint8),
    "coarse": np.array(_COARSE, np.uint8),
    "up6": np.array(_UP6, np.uint8),
}
NUM_LABELS = {"fine": 24, "coarse": 14, "up6": 6}
COARSE_NAMES = (
    "torso", "right_hand", "left_hand", "left_foot", "right_foot", "upper_leg_right",
    "upper_leg_left", "lower_leg_right", "lower_leg_left", "upper_arm_left",
    "upper_arm_right", "lower_arm_left", "lower_arm_right", "head",
)  # fmt: skip
UP6_NAMES = ("head", "torso", "left_arm", "right_arm", "left_leg", "right_leg")
# DensePose POINT_LABEL_SYMMETRIES: part index of the mirror image.
PART_SYMMETRY = np.array([0, 1, 2, 4, 3, 6, 5, 8, 7, 10, 9, 12, 11, 14, 13, 16, 15, 18, 17, 20, 19, 22, 21, 24, 23])


def _lut(scheme: str) -> np.ndarray:
    if scheme not in SCHEMES:
        raise RenderError(f"part masks: unknown scheme {scheme!r}; expected one of {sorted(SCHEMES)}")
    return SCHEMES[scheme]


def part_labels(index: np.ndarray, scheme: str = "coarse") -> np.ndarray:
    """(H, W) uint8 part index 0..24 (or an (H, W, 3) IUV image) -> (H, W) uint8 labels."""
    index = np.asarray(index)
    if index.ndim == 3:
        index = index[..., 0]
    if index.size and index.max() > 24:
        raise RenderError(f"part masks: expected index in 0..24, found max {int(index.max())}")
    return _lut(scheme)[index]


def part_masks(index: np.ndarray, scheme: str = "coarse") -> np.ndarray:
    """(H, W) part index (or IUV image) -> (K, H, W) bool, mask k-1 for label k (K = 24, 14, 6)."""
    labels = part_labels(index, scheme)
    return labels[None] == np.arange(1, NUM_LABELS[scheme] + 1, dtype=np.uint8)[:, None, None]


def silhouette(index: np.ndarray) -> np.ndarray:
    """(H, W) bool foreground."""
    index = np.asarray(index)
    return (index[..., 0] if index.ndim == 3 else index) > 0


def flip_iuv(iuv: np.ndarray, uv_flip: np.ndarray) -> np.ndarray:
    """Mirror (..., H, W, 3) uint8 IUV images (x -> W - 1 - x) with a template atlas's
    rules: parts swapped (PART_SYMMETRY), U, V through its ``uv_flip`` (25, 2, 3) table.
    Delegates to mocagen.body.atlas.flip_iuv, which owns the atlas layout."""
    from mocagen.body.atlas import flip_iuv as atlas_flip

    return atlas_flip(iuv, uv_flip)
