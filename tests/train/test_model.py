"""The network's parts against hand-computed values: the per-part statistics (model.part_stats)
and HMR's per-joint adversarial prior."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mocagen.train.model import (
    NUM_JOINTS,
    PART_STATS,
    QUADRATIC_STATS,
    DenseRaC,
    Discriminators,
    part_stats,
    quadratic_stats,
    stats_dim,
)
from mocagen.train.rotations_torch import chordal_mean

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


@pytest.mark.parametrize("stats, width, rows", [(part_stats, PART_STATS, (60, 61)),  # 3 pixels < min_pixels 4
                                               (quadratic_stats, QUADRATIC_STATS, (60, 62))])  # 6 < 8
def test_part_stats_tiny_part_is_absent_and_batch_items_are_independent(stats, width, rows):
    small = _rect_image(part=7, rows=rows, cols=(60, 63))
    both = torch.cat([_rect_image(), small])
    f = stats(both).reshape(2, 24, width)
    assert torch.count_nonzero(f[1]) == 0
    torch.testing.assert_close(f[0], stats(_rect_image()).reshape(24, width))


def test_quadratic_stats_of_a_flat_chart_are_its_jacobian_and_no_bend():
    f = quadratic_stats(_rect_image()).reshape(24, QUADRATIC_STATS).numpy()
    px = 2.0 / (W - 1)
    # coefficients of dU, dV, dU^2, dU dV, dV^2 for x, then y: an affine chart has no bend (the
    # 1e-4 ridge on var(U) ~ 0.086 shrinks the slopes by ~0.1%)
    np.testing.assert_allclose(f[4, :4], [60 * px, 0.0, 0.0, 30 * px], rtol=2e-3, atol=1e-4)
    np.testing.assert_allclose(f[4, 4:], 0.0, atol=1e-3)
    assert np.count_nonzero(np.delete(f, 4, 0)) == 0


def test_quadratic_stats_read_a_bent_chart_exactly():
    """x = s U^2 along the part (U = sqrt of the column's share): centred, x - mean x =
    2 s mean(U) dU + s dU^2 + const; y = 30 px of V, straight."""
    img = _rect_image()
    r0, r1, c0, c1 = 10, 41, 20, 81
    t = torch.arange(c1 - c0, dtype=torch.float32) / (c1 - 1 - c0)
    img[0, 1, r0:r1, c0:c1] = t.sqrt()
    f = quadratic_stats(img, ridge=1e-9).reshape(24, QUADRATIC_STATS).numpy()[4]
    px = 2.0 / (W - 1)
    s = 60 * px  # x runs 60 px as U^2 runs 0 -> 1
    mean_u = float(t.sqrt().mean())
    np.testing.assert_allclose(f[[0, 4]], [2 * s * mean_u, s], rtol=1e-3)  # x: dU, dU^2
    np.testing.assert_allclose(f[[2, 6, 8]], 0.0, atol=1e-3)  # x: no dV, dU dV, dV^2
    np.testing.assert_allclose(f[3], 30 * px, rtol=1e-3)  # y: dV
    np.testing.assert_allclose(f[[1, 5, 7, 9]], 0.0, atol=1e-3)  # y: nothing else
    # the default 1e-4 ridge shrinks the bend a little (var(dU^2) here is ~0.004), not the slope
    g = quadratic_stats(img).reshape(24, QUADRATIC_STATS).numpy()[4]
    assert 0.95 * s < g[4] < s
    np.testing.assert_allclose(g[0], f[0], rtol=1e-2)
    # the affine fit reads the same chart's slope only: one number for x along the part
    assert abs(float(part_stats(img).reshape(24, PART_STATS)[4, 6]) - 2 * s * mean_u) > 0.05 * s


def test_quadratic_stats_join_the_statistics_of_both_readers():
    both = torch.cat([_rect_image(), _rect_image(rows=(10, 71))])
    assert stats_dim("quadratic") == 24 * (PART_STATS + QUADRATIC_STATS) == 528
    net = DenseRaC("tiny", hidden=64, encoding="onehot", part_stats=True, pose_reader="stats", stats_readers=2,
                   stats_fit="quadratic").eval()  # fmt: skip
    assert net.stats[1].in_features == 528 and all(h[0].in_features == 528 for h in net.stats_pose)
    assert net(both)["rotmat"].shape == (2, NUM_JOINTS, 3, 3)
    with pytest.raises(ValueError, match="model.stats_fit: expected one of"):
        DenseRaC("tiny", part_stats=True, stats_fit="cubic")


def test_part_stats_branch_joins_the_regressor_and_moves_beta():
    torch.manual_seed(0)
    net = DenseRaC("tiny", hidden=64, encoding="onehot", part_stats=True).eval()
    plain = DenseRaC("tiny", hidden=64, encoding="onehot")
    assert net.regressor.fc1.in_features == plain.regressor.fc1.in_features + 512
    out = net(torch.cat([_rect_image(), _rect_image(rows=(10, 71))]))
    assert out["beta"].shape == (2, 50) and out["rotmat"].shape == (2, NUM_JOINTS, 3, 3)
    out["beta"].sum().backward()
    assert net.stats[1].weight.grad.abs().sum() > 0  # the statistics reach beta


def _rot_x(deg: float) -> torch.Tensor:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return torch.tensor([[1.0, 0, 0], [0, c, -s], [0, s, c]], dtype=torch.float32)


def test_chordal_mean_of_two_rotations_about_one_axis_halves_the_angle():
    m = chordal_mean(_rot_x(10.0), _rot_x(50.0))
    torch.testing.assert_close(m, _rot_x(30.0), atol=1e-6, rtol=0)


def _geodesic_deg(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    c = ((a.transpose(-1, -2) @ b).diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2
    return torch.rad2deg(torch.arccos(c.clamp(-1, 1)))


def test_second_pose_reader_trains_on_its_own_and_gives_the_rotations_in_eval_mode():
    torch.manual_seed(0)
    net = DenseRaC("tiny", hidden=64, encoding="onehot", dropout=0.0, part_stats=True, pose_reader="mean")
    img = torch.cat([_rect_image(), _rect_image(rows=(10, 71))])
    out = net(img)  # training: the regressor's rotations, the second reader's beside them
    net.stats_pose, reader = None, net.stats_pose
    torch.testing.assert_close(out["rotmat"], net(img)["rotmat"])  # not averaged while training
    net.stats_pose = reader
    out["rotmat_stats"].sum().backward()
    assert net.regressor.fc1.weight.grad is None  # the second reader has its own loss and layers
    assert net.stats_pose[-1].weight.grad.abs().sum() > 0
    with torch.no_grad():  # the second reader turns the left elbow (joint 15) by 40 deg about x
        j = 15
        net.stats_pose[-1].bias[6 * j : 6 * j + 6] = torch.cat([_rot_x(40.0)[:, 0], _rot_x(40.0)[:, 1]]) - net.regressor.mean_params[6 * j : 6 * j + 6]
        net.stats_pose[-1].bias[0:6] = torch.tensor([0.0, 1.0, 0.0, 1.0, 0.0, 0.0])  # and the root
    net.eval()
    with torch.no_grad():
        both = net(img)
        net.stats_pose, reader = None, net.stats_pose
        alone = net(img)["rotmat"]
        net.stats_pose = reader
    second = both["rotmat_stats"]
    torch.testing.assert_close(both["rotmat"][:, 0], alone[:, 0])  # the root is the regressor's
    torch.testing.assert_close(both["rotmat"][:, 1:], chordal_mean(alone[:, 1:], second[:, 1:]))
    apart = _geodesic_deg(alone[:, j], second[:, j])
    assert bool((apart > 20).all())
    torch.testing.assert_close(_geodesic_deg(both["rotmat"][:, j], alone[:, j]), apart / 2, atol=0.05, rtol=0)
    net.pose_reader = "stats"  # the second reader's rotations, the regressor's root
    with torch.no_grad():
        own = net(img)["rotmat"]
    torch.testing.assert_close(own[:, 0], alone[:, 0])
    torch.testing.assert_close(own[:, 1:], second[:, 1:])
    assert float(_geodesic_deg(own[:, j], alone[:, j]).min()) > 20


def test_several_stats_readers_each_learn_on_their_own_and_are_averaged():
    """model.stats_readers 3: three MLPs of their own initial weights; rotmat_stats is their chordal
    mean (10, 30 and 50 deg about one axis at a joint: 30 deg), each gets the gradient of its own
    rotation error only, and one reader keeps the parameter names of a single Sequential."""
    torch.manual_seed(0)
    net = DenseRaC("tiny", hidden=64, encoding="onehot", dropout=0.0, part_stats=True, pose_reader="stats",
                   stats_readers=3)  # fmt: skip
    assert [k for k in net.state_dict() if k.startswith("stats_pose.")][:2] == ["stats_pose.0.0.weight", "stats_pose.0.0.bias"]
    one = DenseRaC("tiny", hidden=64, encoding="onehot", dropout=0.0, part_stats=True, pose_reader="stats")
    assert [k for k in one.state_dict() if k.startswith("stats_pose.")][:2] == ["stats_pose.0.weight", "stats_pose.0.bias"]
    first = [h[0].weight.detach().clone() for h in net.stats_pose]
    assert float((first[0] - first[1]).abs().max()) > 1e-3  # their own initial weights
    img = torch.cat([_rect_image(), _rect_image(rows=(10, 71))])
    j = 15
    with torch.no_grad():
        for h, deg in zip(net.stats_pose, (10.0, 30.0, 50.0), strict=True):
            h[-1].bias[6 * j : 6 * j + 6] = torch.cat([_rot_x(deg)[:, 0], _rot_x(deg)[:, 1]]) - net.regressor.mean_params[6 * j : 6 * j + 6]
    net.eval()
    with torch.no_grad():
        out = net(img)
    assert tuple(out["rotmat_stats_heads"].shape) == (2, 3, NUM_JOINTS, 3, 3)
    torch.testing.assert_close(out["rotmat_stats"][:, j], _rot_x(30.0).expand(2, 3, 3), atol=1e-5, rtol=0)
    torch.testing.assert_close(out["rotmat"][:, j], out["rotmat_stats"][:, j])
    net.train()
    out = net(img)
    out["rotmat_stats_heads"][:, 1].sum().backward()  # the second MLP's output alone
    grads = [float(h[-1].weight.grad.abs().sum()) if h[-1].weight.grad is not None else 0.0 for h in net.stats_pose]
    assert grads[0] == 0.0 and grads[2] == 0.0 and grads[1] > 0
    with pytest.raises(ValueError) as info:
        DenseRaC("tiny", hidden=64, part_stats=True, stats_readers=2)
    assert str(info.value) == "model.stats_readers: 2 needs 1, or model.pose_reader stats or mean"


def test_second_pose_reader_needs_part_stats():
    with pytest.raises(ValueError) as info:
        DenseRaC("tiny", hidden=64, pose_reader="stats")
    assert str(info.value) == "model.pose_reader: stats needs model.part_stats: true"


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
