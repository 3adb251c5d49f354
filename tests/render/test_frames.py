"""Frame annotation (render.frames): skinning, the fused keypoint operator and joint
visibility against direct references."""

from __future__ import annotations

import numpy as np

from mocagen.body.lbs import ShapedBody, skin_vertices
from mocagen.body.template import load_template
from mocagen.render.frames import joints_visible, keypoint_operator


def _reference_lbs(t, body: ShapedBody, world: np.ndarray) -> np.ndarray:
    """Per-vertex linear blend skinning written out: v = sum_j w_vj G_j (x_v - rest_j)."""
    rel = body.rest_vertices[:, None, :] - body.rest_joints[t.skin_indices]  # (V, K, 3)
    out = np.zeros((len(world), len(rel), 3))
    for k in range(t.skin_indices.shape[1]):
        G = world[:, t.skin_indices[:, k]]  # (T, V, 4, 4)
        moved = np.einsum("tvab,vb->tva", G[..., :3, :3], rel[:, k]) + G[..., :3, 3]
        out += t.skin_weights[None, :, k, None] * moved
    return out


def test_skinning_and_keypoint_operator_match_references(tiny_template_path) -> None:
    t = load_template(tiny_template_path)
    rng = np.random.default_rng(1)
    body = ShapedBody(t, rng.normal(size=50).astype(np.float32))
    theta = rng.normal(size=(9, 58, 3)) * 0.4
    world = body.world(theta, rng.normal(size=(9, 3)))
    ref = _reference_lbs(t, body, world)
    verts = skin_vertices(body.operator, world, body.rest_joints)
    assert verts.shape == (9, t.num_vertices, 3) and verts.dtype == np.float32 and verts.flags.c_contiguous
    assert np.abs(verts - ref).max() < 1e-5  # metres
    one = skin_vertices(body.operator, world[4:5], body.rest_joints)  # T = 1 takes the same path
    assert one.shape == (1, t.num_vertices, 3) and np.abs(one[0] - ref[4]).max() < 1e-5
    kp = skin_vertices(keypoint_operator(body), world, body.rest_joints)
    assert kp.shape == (9, 31, 3)
    np.testing.assert_allclose(kp[3, :14], t.lsp14_regressor @ ref[3], atol=1e-5)
    np.testing.assert_allclose(kp[8, 14:], t.coco17_regressor @ ref[8], atol=1e-5)


def _reference_visible(j2d, jz, depth, tol, index, allowed):
    """The rule written out joint by joint: surface at the nearest pixel (or the nearest
    foreground depth of its 3 x 3 window when that pixel is background) within tolerance in
    front of the joint, and one of the joint's own parts within 1 px."""
    H, W = depth.shape
    out = np.zeros(len(j2d), bool)
    for j, (u, v) in enumerate(j2d):
        c, r = int(np.rint(u)), int(np.rint(v))
        if not (0 <= c < W and 0 <= r < H):
            continue
        win = depth[max(r - 1, 0) : r + 2, max(c - 1, 0) : c + 2]
        surface = depth[r, c] if depth[r, c] > 0 else (win[win > 0].min() if (win > 0).any() else 0.0)
        parts = index[np.clip(r + np.arange(-1, 2), 0, H - 1)][:, np.clip(c + np.arange(-1, 2), 0, W - 1)]
        out[j] = surface > 0 and jz[j] - surface <= tol[j] and allowed[j, parts.ravel()].any()
    return out


def test_joints_visible_batch_equals_single_frames() -> None:
    rng = np.random.default_rng(3)
    T, J, H, W = 4, 58, 40, 50
    depth = np.where(rng.random((T, H, W)) < 0.6, rng.uniform(2.0, 3.0, (T, H, W)), 0.0).astype(np.float32)
    index = np.where(depth > 0, rng.integers(1, 25, (T, H, W)), 0).astype(np.uint8)
    joints2d = rng.uniform(-3, 52, (T, J, 2)).astype(np.float32)  # some outside the image
    joints_depth = rng.uniform(2.0, 3.2, (T, J))
    tolerance = rng.uniform(0.05, 0.3, J)
    allowed = rng.random((J, 25)) < 0.5
    batch = joints_visible(joints2d, joints_depth, depth, tolerance, index, allowed)
    assert batch.shape == (T, J)
    single = np.stack([joints_visible(joints2d[k], joints_depth[k], depth[k], tolerance, index[k], allowed) for k in range(T)])
    np.testing.assert_array_equal(batch, single)
    want = np.stack([_reference_visible(joints2d[k], joints_depth[k], depth[k], tolerance, index[k], allowed) for k in range(T)])
    np.testing.assert_array_equal(batch, want)
    assert 0 < batch.sum() < batch.size  # both outcomes occur
