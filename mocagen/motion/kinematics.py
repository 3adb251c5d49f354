"""Forward kinematics of a :class:`~mocagen.motion.clip.SourceClip` (numpy, batched
over frames). Used for unit inference, tests and by the retargeter.
"""

from __future__ import annotations

import numpy as np

from mocagen.motion.clip import SourceClip


def forward_kinematics(
    parents: np.ndarray,
    rotations: np.ndarray,
    root_translation: np.ndarray,
    offsets: np.ndarray,
    local_translations: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """World rotations and positions of every joint.

    Args:
        parents: (J,) int, -1 for the root, ``parents[j] < j``.
        rotations: (T, J, 3, 3) local rotations.
        root_translation: (T, 3) world position of joint 0.
        offsets: (J, 3) rest offsets in the parent frame.
        local_translations: (T, J, 3) or None; replaces ``offsets`` per frame.

    Returns:
        world_rotations (T, J, 3, 3) and world_positions (T, J, 3), float64.
    """
    num_frames, num_joints = rotations.shape[:2]
    world_r = np.empty((num_frames, num_joints, 3, 3))
    world_p = np.empty((num_frames, num_joints, 3))
    for j in range(num_joints):
        p = int(parents[j])
        if p < 0:
            world_r[:, j] = rotations[:, j]
            world_p[:, j] = root_translation
            continue
        local_t = offsets[j] if local_translations is None else local_translations[:, j]
        world_r[:, j] = world_r[:, p] @ rotations[:, j]
        world_p[:, j] = world_p[:, p] + np.einsum("tab,tb->ta", world_r[:, p], np.broadcast_to(local_t, (num_frames, 3)))
    return world_r, world_p


def clip_world_positions(clip: SourceClip, frames: np.ndarray | slice | None = None) -> np.ndarray:
    """World joint positions of ``clip`` in metres, source axes: (T', J, 3) float64.

    ``frames`` selects frames (index array or slice) before FK, to keep it cheap.
    """
    sel = slice(None) if frames is None else frames
    local_t = None if clip.local_translations is None else clip.local_translations[sel]
    _, pos = forward_kinematics(
        clip.parents, clip.rotations[sel], clip.root_translation[sel], clip.offsets, local_t
    )
    return pos


def end_site_positions(
    world_r: np.ndarray, world_p: np.ndarray, site_parents: np.ndarray, site_offsets: np.ndarray
) -> np.ndarray:
    """World positions (T, E, 3) of end sites with parents (E,) and offsets (E, 3)."""
    if len(site_parents) == 0:
        return np.zeros((world_p.shape[0], 0, 3))
    idx = np.asarray(site_parents, dtype=np.int64)
    return world_p[:, idx] + np.einsum("teab,eb->tea", world_r[:, idx], site_offsets)
