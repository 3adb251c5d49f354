"""Part masks from I, and the seam-split render mesh (no GL)."""

from __future__ import annotations

import numpy as np
import pytest

from mocagen.errors import RenderError
from mocagen.render.masks import (
    COARSE_NAMES,
    PART_SYMMETRY,
    flip_iuv,
    part_labels,
    part_masks,
    silhouette,
)
from mocagen.render.mesh import as_render_mesh, split_seams


def test_coarse_and_up6_tables() -> None:
    index = np.arange(25, dtype=np.uint8).reshape(5, 5)
    coarse = part_labels(index, "coarse")
    # dp_masks order: torso, R hand, L hand, L foot, R foot, UpLeg R, UpLeg L, LowLeg R, LowLeg L,
    # UpArm L, UpArm R, LowArm L, LowArm R, Head
    expect = [0, 1, 1, 2, 3, 4, 5, 6, 7, 6, 7, 8, 9, 8, 9, 10, 11, 10, 11, 12, 13, 12, 13, 14, 14]
    np.testing.assert_array_equal(coarse.ravel(), expect)
    assert COARSE_NAMES[coarse.ravel()[3] - 1] == "right_hand"
    up6 = part_labels(index, "up6").ravel()
    assert up6[23] == up6[24] == 1 and up6[1] == up6[2] == 2
    assert set(up6[[4, 15, 17, 19, 21]]) == {3}  # left arm incl. left hand
    assert set(up6[[3, 16, 18, 20, 22]]) == {4}
    assert set(up6[[5, 8, 10, 12, 14]]) == {5}  # left leg incl. left foot
    assert set(up6[[6, 7, 9, 11, 13]]) == {6}
    masks = part_masks(index, "coarse")
    assert masks.shape == (14, 5, 5) and masks.sum() == 24  # every foreground pixel in one mask
    assert part_masks(index, "fine").shape == (24, 5, 5)
    assert silhouette(index).sum() == 24
    with pytest.raises(RenderError, match="scheme"):
        part_labels(index, "smpl")
    with pytest.raises(RenderError, match="0..24"):
        part_labels(np.full((2, 2), 30, np.uint8))


def test_flip_iuv() -> None:
    from mocagen.body.atlas_layout import v1_uv_flip

    table = v1_uv_flip()
    table[1] = [[1.0, 0.0, 0.0], [0.0, -1.0, 1.0]]  # torso back: V -> 1 - V
    table[3] = table[4] = [[-1.0, 0.0, 1.0], [0.0, 1.0, 0.0]]  # hands: U -> 1 - U
    iuv = np.zeros((4, 6, 3), np.uint8)
    iuv[1, 0] = (3, 10, 20)  # right hand on the left edge
    iuv[2, 1] = (1, 30, 40)  # torso
    out = flip_iuv(iuv, table)
    assert tuple(out[1, 5]) == (4, 245, 20) and out[1, 0, 0] == 0
    assert tuple(out[2, 4]) == (1, 30, 215)
    np.testing.assert_array_equal(flip_iuv(out, table), iuv)
    assert (PART_SYMMETRY[PART_SYMMETRY] == np.arange(25)).all()


def test_split_seams_counts_and_attributes() -> None:
    # a quad of two faces sharing an edge; the second face has another UV on vertex 2
    faces = np.array([[0, 1, 2], [2, 1, 3]])
    parts = np.array([1, 1])
    uv = np.array([[[0, 0], [1, 0], [0, 1]], [[0.5, 0.5], [1, 0], [1, 1]]], np.float32)
    m = split_seams(faces, parts, uv)
    assert m.num_vertices == 5  # vertex 2 split in two, vertex 1 shared
    assert sorted(m.face_order) == [0, 1]
    np.testing.assert_array_equal(m.vertex_index[m.faces], faces[m.face_order])
    np.testing.assert_array_equal(m.uv[m.faces], uv[m.face_order])
    # a part seam splits too
    m2 = split_seams(faces, np.array([1, 2]), np.array([[[0, 0], [1, 0], [0, 1]], [[0, 1], [1, 0], [1, 1]]], np.float32))
    assert m2.num_vertices == 6 and (m2.part[m2.faces] == np.array([[1], [2]])[m2.face_order]).all()
    pos = np.arange(12, dtype=np.float32).reshape(4, 3)
    np.testing.assert_array_equal(m.expand(pos), pos[m.vertex_index])


def test_split_seams_on_fake_body(fake_body) -> None:
    b = fake_body
    m = as_render_mesh(b)
    assert m.num_vertices >= len(b.vertices)
    np.testing.assert_array_equal(np.sort(m.face_order), np.arange(len(b.faces)))  # a permutation
    np.testing.assert_array_equal(m.vertex_index[m.faces], b.faces[m.face_order])
    np.testing.assert_array_equal(m.uv[m.faces], b.corner_uv[m.face_order])
    np.testing.assert_array_equal(m.part[m.faces], np.repeat(b.face_parts[m.face_order, None], 3, 1))
    # vertices are numbered by first use in drawing order
    _, first = np.unique(m.faces.reshape(-1), return_index=True)
    assert (np.diff(first) > 0).all()


def test_split_seams_errors() -> None:
    faces = np.array([[0, 1, 2]])
    uv = np.zeros((1, 3, 2), np.float32)
    with pytest.raises(RenderError, match="face_parts: expected 1..24"):
        split_seams(faces, np.array([25]), uv)
    with pytest.raises(RenderError, match="corner_uv"):
        split_seams(faces, np.array([1]), uv + 2)
    with pytest.raises(RenderError, match="expected faces"):
        split_seams(faces, np.array([1, 2]), uv)
    with pytest.raises(RenderError, match="expected a Template"):
        as_render_mesh(object())


def _fifo_misses(faces: np.ndarray, size: int = 32) -> float:
    """Average cache miss ratio (vertex shadings per triangle) of a FIFO vertex cache."""
    from collections import deque

    cache: deque[int] = deque(maxlen=size)
    misses = 0
    for v in faces.reshape(-1).tolist():
        if v not in cache:
            misses += 1
            cache.append(v)
    return misses / len(faces)


def test_vertex_cache_order_is_a_permutation_with_locality() -> None:
    from mocagen.render.mesh import vertex_cache_order

    n = 40  # a 40 x 40 grid of quads, two triangles each, in random order
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([b, d, c], 1)])
    faces = faces[np.random.default_rng(0).permutation(len(faces))]
    order = vertex_cache_order(faces, (n + 1) ** 2)
    np.testing.assert_array_equal(np.sort(order), np.arange(len(faces)))
    assert _fifo_misses(faces) > 2.5  # random order: nearly every corner misses
    assert _fifo_misses(faces[order]) < 0.9  # Tipsify's paper: ~0.7 on regular meshes at size 32
    np.testing.assert_array_equal(vertex_cache_order(faces, (n + 1) ** 2), order)  # deterministic
