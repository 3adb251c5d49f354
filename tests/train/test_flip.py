"""Augmentation consistency: rendering the flipped ground truth reproduces the flipped image,
and every target moves with the image under reflection, scale, rotation and translation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mocagen.shards.reader import open_dataset
from mocagen.train.body_torch import BodyModel
from mocagen.train.data import AugmentConfig, ShardDataset, flip_pose, shape_flip_signs
from mocagen.train.losses import posed
from mocagen.train.render_torch import SoftRenderer, weak_perspective

SIZE = 64


def _setup(template, root):
    ds = ShardDataset(open_dataset(root)["train"], template, input_res=SIZE, render_res=SIZE, num_correspondences=200,
                      augment=AugmentConfig(enabled=False))  # fmt: skip
    return ds, BodyModel(template), SoftRenderer(template, res=SIZE, image_size=SIZE, samples=60000)


def _render(body, rend, s):
    v, j = posed(body, torch.as_tensor(s["rotmat"])[None].float(), torch.as_tensor(s["beta"])[None].float())
    out = rend.hard(v, torch.as_tensor(s["cam"])[None].float())
    return out["I"][0].numpy(), out["uv"][0].numpy(), v[0], j[0]


def _agree(a, b):
    fg = (a > 0) | (b > 0)
    return float((a == b)[fg].mean())


def _flip_checks(template, root, index):
    ds, body, rend = _setup(template, root)
    plain, flipped = (ds.to_tensors(ds.augmented(index, flip=f)) for f in (False, True))
    pf = np.asarray(template.part_flip)
    I0, uv0, v0, j0 = _render(body, rend, plain)
    I1, uv1, v1, j1 = _render(body, rend, flipped)
    # 1. render(flip(gt)) == flip(render(gt)): labels through part_flip, U, V through the
    #    template's per-part uv_flip table (mocagen.body.atlas.flip_iuv).
    from mocagen.body.atlas_layout import apply_uv_flip

    I0f, uv0f = pf[I0[:, ::-1]], uv0[:, ::-1].copy()
    assert _agree(I1, I0f) >= 0.99  # a wrong pose rule gives 0.57-0.71, no part flip 0.2-0.3
    both = (I1 == I0f) & (I1 > 0)
    kept = np.abs(uv1[both] - uv0f[both]).mean()
    uv0f = apply_uv_flip(uv0f, I0f, np.asarray(template.uv_flip, np.float64))
    err = np.abs(uv1[both] - uv0f[both]).mean()
    assert err < 0.02
    assert kept > 2 * max(err, 0.01)  # the table matters
    # 2. The flipped stored image matches the render of the flipped ground truth as well as unflipped ones do.
    img0 = (plain["image"][0].numpy() * 24).round().astype(int)
    img1 = (flipped["image"][0].numpy() * 24).round().astype(int)
    np.testing.assert_array_equal(img1, pf[img0[:, ::-1]])
    a0, a1 = _agree(I0, img0), _agree(I1, img1)
    assert a0 >= 0.75 and abs(a1 - a0) < 0.03, (a0, a1)
    # 3. 2-D joints and dense correspondences reproject through the flipped camera (px).
    for s, v, j in ((plain, v0, j0), (flipped, v1, j1)):
        cam = s["cam"][None].float()
        err_j = (weak_perspective(j[None], cam)[0] - s["joints2d"]).norm(dim=-1) * SIZE / 2
        assert err_j[s["vis"] > 0].max() < 1.5
        pts = (v[s["corr_tri"]] * s["corr_bary"][..., None]).sum(1)
        err_c = (weak_perspective(pts[None], cam)[0] - s["corr_xy"]).norm(dim=-1) * SIZE / 2
        assert err_c[s["corr_w"] > 0].mean() < 1.0 and (s["corr_w"] > 0).sum() >= 100


def test_flip_consistency_synthetic(fake_dataset, synth_template):
    for index in (0, 13, 30):
        _flip_checks(synth_template, fake_dataset, index)


@pytest.fixture(scope="module")
def real_dataset(template, tmp_path_factory):
    from train_fakes import write_fake_dataset

    return write_fake_dataset(tmp_path_factory.mktemp("real_ds"), template, {"train": 1}, frames=2, size=SIZE)


def test_flip_consistency_real_template(template, real_dataset):
    signs = shape_flip_signs(template)
    assert (signs == -1).sum() >= 1 and (signs == 1).sum() >= 25  # antisymmetric components exist
    _flip_checks(template, real_dataset, 1)


def test_flip_twice_is_identity(fake_dataset, synth_template):
    ds = ShardDataset(open_dataset(fake_dataset)["train"], synth_template, input_res=SIZE, render_res=32)
    s = ds.raw(5)
    orig = {k: v.copy() for k, v in s.items()}
    ds.apply_flip(s)
    assert np.abs(s["pose"] - orig["pose"]).max() > 0.01
    ds.apply_flip(s)
    for k in ("iuv", "pose", "joints3d", "joints2d", "cam", "corr_px", "corr_tri"):
        np.testing.assert_allclose(s[k], orig[k], atol=1e-9, err_msg=k)
    assert (shape_flip_signs(synth_template) == 1).all()  # its shape space is symmetrised
    theta = np.random.default_rng(0).normal(size=(58, 3))
    np.testing.assert_allclose(flip_pose(flip_pose(theta, synth_template.joint_flip), synth_template.joint_flip), theta)


def test_scale_translate_keep_projection(fake_dataset, synth_template):
    ds, body, _ = _setup(synth_template, fake_dataset)
    base = ds.to_tensors(ds.raw(7))
    s = ds.raw(7)
    ds.apply_affine(s, 1.15, np.array([0.1, -0.08]))
    aug = ds.to_tensors(s)
    assert abs(float(aug["cam"][0] / base["cam"][0]) - 1.15) < 1e-5
    _, j = posed(body, aug["rotmat"][None], aug["beta"][None])
    err = (weak_perspective(j, aug["cam"][None])[0] - aug["joints2d"]).norm(dim=-1) * SIZE / 2
    assert err[aug["vis"] > 0].max() < 1.5
    # the warped image moved with the targets: foreground centroid moved by a*c + d
    ys, xs = np.nonzero(s["iuv"][..., 0])
    ys0, xs0 = np.nonzero(ds.raw(7)["iuv"][..., 0])
    c0 = 2 * np.array([xs0.mean(), ys0.mean()]) / SIZE - 1
    c1 = 2 * np.array([xs.mean(), ys.mean()]) / SIZE - 1
    np.testing.assert_allclose(c1, 1.15 * c0 + np.array([0.1, -0.08]), atol=0.05)


@pytest.mark.parametrize("angle", [30.0, -90.0])
def test_rotation_turns_image_and_every_target_alike(fake_dataset, synth_template, angle):
    """In-plane rotation (augment.rotate): the rendered rotated ground truth is the warped image,
    and the 2-D joints, correspondences and pelvis-relative 3-D joints follow the rotated pose."""
    ds, body, rend = _setup(synth_template, fake_dataset)
    index = 13
    plain = ds.to_tensors(ds.raw(index))
    s = ds.raw(index)
    ds.apply_affine(s, 0.9, np.array([0.05, -0.03]), angle)
    rot = ds.to_tensors(s)
    I0, _, _, _ = _render(body, rend, plain)
    I1, _, v1, j1 = _render(body, rend, rot)
    img0 = (plain["image"][0].numpy() * 24).round().astype(int)
    img1 = (rot["image"][0].numpy() * 24).round().astype(int)
    a0, a1 = _agree(I0, img0), _agree(I1, img1)
    assert a0 >= 0.75 and a1 >= a0 - 0.1, (a0, a1)  # nearest-neighbour resampling of a 64 px crop costs <= 0.08
    cam = rot["cam"][None].float()
    err_j = (weak_perspective(j1[None], cam)[0] - rot["joints2d"]).norm(dim=-1) * SIZE / 2
    assert err_j[rot["vis"] > 0].max() < 1.5
    pts = (v1[rot["corr_tri"]] * rot["corr_bary"][..., None]).sum(1)
    err_c = (weak_perspective(pts[None], cam)[0] - rot["corr_xy"]).norm(dim=-1) * SIZE / 2
    assert err_c[rot["corr_w"] > 0].mean() < 1.0
    j1 = j1.numpy()
    np.testing.assert_allclose(j1 - j1[1], rot["joints3d"].numpy(), atol=2e-4)  # pelvis-relative, metres
    # the image really turned: the foreground's principal axis moved by the angle (mod 180)
    def axis(img):
        ys, xs = np.nonzero(img)
        w, v = np.linalg.eigh(np.cov(np.stack([xs, ys])))
        return np.degrees(np.arctan2(v[1, -1], v[0, -1]))
    turn = (axis(img1) - axis(img0) - angle + 90.0) % 180.0 - 90.0
    assert abs(turn) < 8.0, turn
    # the pose rule matters: the unrotated root renders a body that misses the rotated image
    wrong = dict(rot, rotmat=rot["rotmat"].clone())
    wrong["rotmat"][0] = plain["rotmat"][0]
    assert _agree(_render(body, rend, wrong)[0], img1) < 0.5  # 0.02-0.15 at these angles


def test_rotation_draw_is_off_by_default(fake_dataset, synth_template):
    """rotate 0 draws nothing: the other augmentations of every frame stay as they were."""
    cfg = AugmentConfig(enabled=True)
    ds = ShardDataset(open_dataset(fake_dataset)["train"], synth_template, input_res=SIZE, render_res=32, augment=cfg)
    rot = ShardDataset(open_dataset(fake_dataset)["train"], synth_template, input_res=SIZE, render_res=32,
                       augment=AugmentConfig(enabled=True, rotate=20.0))  # fmt: skip
    a, b = ds.augmented(3), rot.augmented(3)
    np.testing.assert_allclose(a["cam"][0], b["cam"][0])  # same scale drawn first
    assert np.abs(a["joints2d"] - b["joints2d"]).max() > 0.5  # the rotation moved the joints


def test_occlusion_blacks_out_and_drops_correspondences(fake_dataset, synth_template):
    cfg = AugmentConfig(enabled=True, flip_prob=0.0, scale=0.0, translate=0.0, occlusion_prob=1.0, occlusion_max=0.5)
    ds = ShardDataset(open_dataset(fake_dataset)["train"], synth_template, input_res=SIZE, render_res=32, augment=cfg)
    plain = ds.raw(3)
    s = ds.augmented(3)
    lost = (plain["iuv"][..., 0] > 0) & (s["iuv"][..., 0] == 0)
    assert lost.sum() > 0 or (s["corr_w"] == plain["corr_w"]).all()
    px = np.rint(s["corr_px"]).astype(int)
    kept = s["corr_w"] > 0
    assert (s["iuv"][px[kept, 1], px[kept, 0], 0] > 0).all()  # kept correspondences sit on visible pixels


def test_recrop_is_predicts_crop_of_the_visible_person(fake_dataset, synth_template):
    """A frame cut below the hips, recropped, equals ``crop_person`` of the same cut frame (predict's
    crop), and the camera and 2-D joints moved with it: the projected joints land on the new pixels."""
    from mocagen.train.densepose_io import PERSON_SHARE, crop_person

    ds, body, _ = _setup(synth_template, fake_dataset)
    s = ds.raw(4)
    ys = np.nonzero(s["iuv"][..., 0].any(1))[0]
    cut = int(ys.min() + 0.5 * (ys.max() - ys.min()))
    s["iuv"] = s["iuv"].copy()
    s["iuv"][cut:] = 0
    want, _ = crop_person(s["iuv"], SIZE, PERSON_SHARE * SIZE)
    cam0 = s["cam"].copy()
    ys, xs = np.nonzero(s["iuv"][..., 0] > 0)
    extent0 = max(xs.max() - xs.min(), ys.max() - ys.min()) + 1
    ds.apply_recrop(s)
    fg_a, fg_b = s["iuv"][..., 0] > 0, want[..., 0] > 0
    assert fg_a.sum() > 0.9 * fg_b.sum() > 100
    assert (fg_a & fg_b).sum() / (fg_a | fg_b).sum() > 0.9  # the same crop up to sub-pixel rounding
    ys, xs = np.nonzero(fg_a)
    extent = max(xs.max() - xs.min(), ys.max() - ys.min()) + 1
    assert abs(extent - PERSON_SHARE * SIZE) <= 1.5
    assert abs(s["cam"][0] / cam0[0] - PERSON_SHARE * SIZE / extent0) < 1e-6  # the body scaled with the box
    t = ds.to_tensors(s)
    _, j = posed(body, t["rotmat"][None], t["beta"][None])
    err = (weak_perspective(j, t["cam"][None])[0] - t["joints2d"]).norm(dim=-1) * SIZE / 2
    assert err[t["vis"] > 0].max() < 1.5


def test_recrop_probability_and_check(fake_dataset, synth_template):
    split = open_dataset(fake_dataset)["train"]
    base = dict(flip_prob=0.0, scale=0.0, translate=0.0, occlusion_prob=0.0)
    plain = ShardDataset(split, synth_template, SIZE, 32, 16, AugmentConfig(**base), seed=1)
    half = ShardDataset(split, synth_template, SIZE, 32, 16, AugmentConfig(**base, recrop=0.5), seed=1)
    hit = sum(not np.array_equal(half[i]["cam"].numpy(), plain[i]["cam"].numpy()) for i in range(len(split)))
    assert 0.25 * len(split) < hit < 0.75 * len(split)
    assert AugmentConfig(recrop=1.5).check() == "augment.recrop: expected a probability in [0, 1], found 1.5"
    assert AugmentConfig(recrop=0.5).check() is None


def _oracle_setup(template, root, split, indices):
    """The dataset's frames and their mirror images, and a 'network' that knows each one's labels."""
    ds = ShardDataset(open_dataset(root)[split], template, input_res=SIZE, render_res=32, augment=AugmentConfig(enabled=False))
    table = {}

    def key(image):
        return np.rint(image.numpy() * np.array([24.0, 255.0, 255.0])[:, None, None]).astype(np.uint8).tobytes()

    plain, mirrored = [], []
    for i in indices:
        for flip, out in ((False, plain), (True, mirrored)):
            t = ds.to_tensors(ds.augmented(i, flip=flip))
            table[key(t["image"])] = t
            out.append(t)

    def oracle(image):
        rows = [table[key(im)] for im in image]
        return {k: torch.stack([r[k].float() for r in rows]) for k in ("rotmat", "beta", "cam")}

    return plain, mirrored, oracle


@pytest.mark.parametrize("which", ["synthetic", "real"])
def test_flip_test_of_an_oracle_returns_each_frames_own_labels(which, request):
    """FlipTest mirrors the image as augment.flip does (the oracle finds the mirrored frame) and
    mirrors its prediction back exactly: pose, beta (antisymmetric components on the real
    template) and the camera's half-pixel offset."""
    from mocagen.train.fliptest import FlipTest

    if which == "synthetic":
        template, root, split, indices = request.getfixturevalue("synth_template"), request.getfixturevalue("fake_dataset"), "train", (0, 13, 30)
    else:
        template, root, split, indices = request.getfixturevalue("template"), request.getfixturevalue("real_dataset"), "train", (0, 1)
    plain, mirrored, oracle = _oracle_setup(template, root, split, indices)
    image = torch.stack([t["image"] for t in plain])
    ft = FlipTest(template, SIZE)
    np.testing.assert_array_equal(ft.mirror_image(image).numpy(), torch.stack([t["image"] for t in mirrored]).numpy())
    back = ft.mirror_prediction(oracle(ft.mirror_image(image)))
    out = ft(oracle, image)
    for k in ("rotmat", "beta", "cam"):
        want = torch.stack([t[k].float() for t in plain])
        assert (back[k] - want).abs().max() < 1e-5, k
        assert (out[k] - want).abs().max() < 1e-5, k
    # the mirrored camera is not the plain one (tx moves), so the comparison above could fail
    tx = torch.stack([t["cam"][1] for t in mirrored]) - torch.stack([t["cam"][1] for t in plain])
    assert tx.abs().min() > 1.0 / SIZE
