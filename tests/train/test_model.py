"""The network's parts against hand-computed values: the per-part statistics (model.part_stats)
and HMR's per-joint adversarial prior."""

from __future__ import annotations

import numpy as np
import torch

from mocagen.train.model import NUM_JOINTS, PART_STATS, DenseRaC, Discriminators, part_stats

H = W = 128


def _rect_image(part=5, rows=(10, 41), cols=(20, 81)):
    """One part on a rectangle, U running 0 -> 1 along x and V along y (the IUV network input)."""
    img = np.zeros((3, H, W), np.float32)
    r0, r1 = rows
    c0, c1 = cols
    rr, cc = np.mgrid[r0:r1, c0:c1]
    img[0, r0:r1, c0:c1] = part / 24.0
    img[1, r0:r1, c0:c1] = (cc - c0) / max(c1 - 1 - c0, 1)
    img[2, r0:r1, c0:c1] = (rr - r0) / max(r1 - 1 - r0, 1)
    return torch.from_numpy(img)[None]


def test_part_stats_jacobian_area_and_centroid_of_a_rectangle():
    f = part_stats(_rect_image()).reshape(24, PART_STATS).numpy()
    p = f[4]  # part 5
    px = 2.0 / (W - 1)  # one pixel in x in [-1, 1]
    # present, area (pixels / image * 24), mean x, y
    assert p[0] == 1.0
    np.testing.assert_allclose(p[1], 31 * 61 / (H * W) * 24.0, rtol=1e-5)
    np.testing.assert_allclose(p[2], -1 + 50 * px, atol=1e-5)
    np.testing.assert_allclose(p[3], -1 + 25 * px, atol=1e-5)
    np.testing.assert_allclose(p[4:6], [0.5, 0.5], atol=1e-5)
    # Jacobian d(x, y)/d(U, V): 60 px per unit U along x, 30 px per unit V along y, no shear;
    # the 1e-3 ridge on var(U) ~ 0.086 and var(V) ~ 0.092 shrinks it by ~1.1%
    J = p[6:10].reshape(2, 2)
    np.testing.assert_allclose(J, [[60 * px, 0.0], [0.0, 30 * px]], rtol=0.02, atol=1e-4)
    assert J[0, 0] < 60 * px and J[1, 1] < 30 * px
    # spread of x and y: std of a uniform run of 61 and 31 pixels
    np.testing.assert_allclose(p[10:12], [np.arange(61).std() * px, np.arange(31).std() * px], rtol=1e-3)  # float32 moments
    # every other part is absent: all zeros
    assert np.count_nonzero(np.delete(f, 4, 0)) == 0


def test_part_stats_tiny_part_is_absent_and_batch_items_are_independent():
    small = _rect_image(part=7, rows=(60, 61), cols=(60, 63))  # 3 pixels < min_pixels 4
    both = torch.cat([_rect_image(), small])
    f = part_stats(both).reshape(2, 24, PART_STATS)
    assert torch.count_nonzero(f[1]) == 0
    torch.testing.assert_close(f[0], part_stats(_rect_image()).reshape(24, PART_STATS))


def test_part_stats_branch_joins_the_regressor_and_moves_beta():
    torch.manual_seed(0)
    net = DenseRaC("tiny", hidden=64, encoding="onehot", part_stats=True).eval()
    plain = DenseRaC("tiny", hidden=64, encoding="onehot")
    assert net.regressor.fc1.in_features == plain.regressor.fc1.in_features + 512
    out = net(torch.cat([_rect_image(), _rect_image(rows=(10, 71))]))
    assert out["beta"].shape == (2, 50) and out["rotmat"].shape == (2, NUM_JOINTS, 3, 3)
    out["beta"].sum().backward()
    assert net.stats[1].weight.grad.abs().sum() > 0  # the statistics reach beta


def test_per_joint_scores_see_only_their_joint():
    torch.manual_seed(0)
    d = Discriminators()
    rot = torch.eye(3).expand(4, NUM_JOINTS, 3, 3).clone()
    joints, pose, shape = d(rot, torch.zeros(4, 50))
    assert joints.shape == (4, NUM_JOINTS - 1) and pose.shape == (4,) and shape.shape == (4,)
    bent = rot.clone()
    c, s = np.cos(0.8), np.sin(0.8)
    bent[:, 10] = torch.tensor([[1.0, 0, 0], [0, c, -s], [0, s, c]])
    j2, p2, s2 = d(bent, torch.zeros(4, 50))
    changed = (j2 - joints).abs().amax(0) > 1e-7
    assert changed.nonzero().flatten().tolist() == [9]  # joint 10 is score 9 (the root has none)
    assert (p2 - pose).abs().max() > 1e-6 and torch.equal(s2, shape)
