"""A small BVH writer (used by the built-in synthesized motions).

Every joint gets ``Zrotation Xrotation Yrotation`` (R = Rz @ Rx @ Ry, degrees); the
root also gets ``Xposition Yposition Zposition`` first. Lengths are written in
centimetres. Leaves get an ``End Site`` with the given offset (or a zero one).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from mocagen.files import write_atomic


def matrix_to_zxy_deg(R: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (..., 3) intrinsic Z, X, Y angles in degrees with R = Rz Rx Ry."""
    from scipy.spatial.transform import Rotation

    flat = np.asarray(R, np.float64).reshape(-1, 3, 3)
    return Rotation.from_matrix(flat).as_euler("ZXY", degrees=True).reshape(R.shape[:-2] + (3,))


def write_bvh(path: str | os.PathLike[str], names: list[str], parents: np.ndarray, offsets_m: np.ndarray,
              rotations: np.ndarray, root_translation_m: np.ndarray, fps: float,
              end_sites_m: dict[int, np.ndarray] | None = None) -> Path:  # fmt: skip
    """Write a BVH file atomically.

    Args:
        names: (J,) joint names; parents (J,) with parents[0] = -1 and parents[j] < j.
        offsets_m: (J, 3) rest offsets in metres (root: ignored, its position is animated).
        rotations: (T, J, 3, 3) local rotations; root_translation_m: (T, 3) metres.
        end_sites_m: leaf joint index -> End Site offset in metres.
    """
    J = len(names)
    kids: list[list[int]] = [[] for _ in range(J)]
    for j in range(1, J):
        kids[int(parents[j])].append(j)
    lines = ["HIERARCHY"]

    def emit(j: int, depth: int) -> None:
        pad = "\t" * depth
        head = "ROOT" if j == 0 else "JOINT"
        lines.append(f"{pad}{head} {names[j]}")
        lines.append(f"{pad}{{")
        off = np.zeros(3) if j == 0 else offsets_m[j] * 100.0
        lines.append(f"{pad}\tOFFSET {off[0]:.6f} {off[1]:.6f} {off[2]:.6f}")
        chans = "6 Xposition Yposition Zposition Zrotation Xrotation Yrotation" if j == 0 else "3 Zrotation Xrotation Yrotation"
        lines.append(f"{pad}\tCHANNELS {chans}")
        for k in kids[j]:
            emit(k, depth + 1)
        if not kids[j]:
            end = (end_sites_m or {}).get(j, np.zeros(3)) * 100.0
            lines.extend([f"{pad}\tEnd Site", f"{pad}\t{{",
                          f"{pad}\t\tOFFSET {end[0]:.6f} {end[1]:.6f} {end[2]:.6f}", f"{pad}\t}}"])  # fmt: skip
        lines.append(f"{pad}}}")

    emit(0, 0)
    order = []

    def walk(j: int) -> None:
        order.append(j)
        for k in kids[j]:
            walk(k)

    walk(0)
    T = rotations.shape[0]
    angles = matrix_to_zxy_deg(rotations[:, order])  # (T, J, 3), file (depth-first) order
    data = np.concatenate([root_translation_m * 100.0, angles.reshape(T, -1)], axis=1)
    lines += ["MOTION", f"Frames: {T}", f"Frame Time: {1.0 / fps:.7f}"]
    lines += [" ".join(f"{v:.5f}" for v in row) for row in data]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_atomic(path, "\n".join(lines) + "\n", encoding="ascii")
