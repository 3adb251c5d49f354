"""The trainer on real `recipes/smoke.yaml` shards (real template + GL renderer): the reader
agrees with the manifest, flipped ground truth renders like the flipped image, dense
correspondences reproject, a short training run stays finite, export and evaluate run."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from train_fakes import train_one_thread

from mocagen.errors import RenderError
from mocagen.shards import open_dataset
from mocagen.train.body_torch import BodyModel
from mocagen.train.data import AugmentConfig, ShardDataset
from mocagen.train.losses import posed
from mocagen.train.render_torch import SoftRenderer, weak_perspective

pytestmark = pytest.mark.gl
MOCAGEN = str(Path(sys.executable).with_name("mocagen"))
SMOKE = Path(__file__).resolve().parents[2] / "recipes" / "smoke.yaml"


@pytest.fixture(scope="module")
def smoke(template, tmp_path_factory) -> Path:
    from mocagen.render.platforms import get_context

    try:
        get_context()
    except RenderError as exc:
        pytest.skip(f"no off-screen GL: {exc}")
    out = tmp_path_factory.mktemp("smoke") / "out"
    args = [MOCAGEN, "build", str(SMOKE), "--no-progress", "--set", f"output.dir={out}", "--set", "sampling.max_frames=4",
            "--workers", "1", "--backend", "serial"]  # fmt: skip
    proc = subprocess.run(args, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return out


def test_reader_matches_manifest(smoke):
    m = json.loads((smoke / "manifest.json").read_text())
    ds = open_dataset(smoke)
    assert ds.splits == ["test", "train"]
    for split in ds.splits:
        listed = [s for s in m["shards"] if s["split"] == split]
        assert len(ds[split]) == sum(s["num_frames"] for s in listed)
        assert len(ds[split].clips()) == sum(s["num_clips"] for s in listed)
    assert {"iuv", "face_id", "barycentric", "pose", "joints2d"} <= set(ds["train"].fields)


def test_flip_and_reprojection_on_real_shards(smoke, template):
    split = open_dataset(smoke)["train"]
    ds = ShardDataset(split, template, 224, 56, 256, AugmentConfig(enabled=False))
    body, hard = BodyModel(template), SoftRenderer(template, res=224, image_size=224, samples=150_000)
    pf = np.asarray(template.part_flip)
    for index in (0, len(ds) // 2, len(ds) - 1):
        agree, images = [], []
        for flip in (False, True):
            s = ds.to_tensors(ds.augmented(index, flip=flip))
            v, j = posed(body, s["rotmat"][None], s["beta"][None])
            labels = hard.hard(v, s["cam"][None])["I"][0].numpy()
            img = (s["image"][0].numpy() * 24).round().astype(int)
            fg = (labels > 0) | (img > 0)
            agree.append((labels == img)[fg].mean())
            pts = (v[0][s["corr_tri"]] * s["corr_bary"][..., None]).sum(1)
            err = (weak_perspective(pts[None], s["cam"][None])[0] - s["corr_xy"]).norm(dim=-1) * 112
            assert err[s["corr_w"] > 0].mean() < 3.0  # weak vs full perspective: a few px at 224
            images.append(img)
        np.testing.assert_array_equal(images[1], pf[images[0][:, ::-1]])
        assert agree[0] > 0.7 and abs(agree[1] - agree[0]) < 0.02, agree


def test_export_spin_of_smoke_test_split(smoke, tmp_path):
    from mocagen.shards.export import export_spin

    npz = np.load(export_spin(smoke, tmp_path / "spin", "test"))
    assert npz["pose"].shape == (8, 72) and (tmp_path / "spin" / npz["imgname"][0]).is_file()
    assert (npz["part"][..., 2] > 0).mean() > 0.5 and np.all(npz["scale"] > 0.1)


def test_training_proof_on_smoke_shards(smoke, tmp_path):
    """200 CPU steps, tiny backbone, 56 train frames: total loss down >= 30%, every term finite."""
    import csv

    from mocagen.train.config import load_config
    from mocagen.train.evaluate import evaluate

    cfg = load_config(None, {
        "data.dataset": str(smoke), "data.batch_size": 8, "data.input_res": 64, "data.render_res": 56,
        "data.correspondences": 64, "model.backbone": "tiny", "model.hidden": 256, "render.samples": 2048,
        "render.radius": 1, "render.sigma": 0.5, "optim.lr_generator": 1e-3, "optim.lr_discriminator": 1e-3,
        "optim.steps": 200, "augment.enabled": False, "output.dir": str(tmp_path), "output.log_every": 1,
    })  # fmt: skip
    ckpt = train_one_thread(cfg)
    rows = list(csv.DictReader(open(tmp_path / "losses.csv")))
    terms = ["rpj", "msk", "adv", "rec", "rgr", "total", "disc"]
    vals = np.array([[float(r[t]) for t in terms] for r in rows])
    assert len(vals) == 200 and np.isfinite(vals).all()
    total = vals[:, 5]
    assert total[-20:].mean() <= 0.7 * total[:10].mean(), (total[:10].mean(), total[-20:].mean())
    for k in (0, 1, 3, 4):  # rpj, msk, rec, rgr all learn
        assert vals[-20:, k].mean() < vals[:10, k].mean(), terms[k]
    m = evaluate(ckpt, split="test")
    assert m["frames"] == 8 and 0 < m["mpjpe_mm"] < 1000 and 0 < m["fg_f1"] <= 1


def _ious(soft_parts, hard_labels):
    """Foreground IoU and mean part IoU (over the parts of the hard render) of argmax(soft) vs hard."""
    soft = soft_parts.argmax(1)
    fg = (((soft > 0) & (hard_labels > 0)).sum() / ((soft > 0) | (hard_labels > 0)).sum()).item()
    parts = []
    for k in range(len(hard_labels)):
        for p in hard_labels[k].unique().tolist():
            if p > 0:
                a, c = soft[k] == p, hard_labels[k] == p
                parts.append(((a & c).sum() / (a | c).sum()).item())
    return fg, float(np.mean(parts))


def test_soft_render_of_ground_truth_matches_its_hard_render(smoke, template):
    """The soft renderer (training settings: 8,192 samples) on real ground-truth bodies against the hard
    render of the same bodies at render_res: block-majority pixels of a 4x (2x at 112) finer grid,
    over the 56 frames of the split."""
    import torch

    split = open_dataset(smoke)["train"]
    body = BodyModel(template)
    for res, bounds in ((56, (0.9, 0.7)), (28, (0.88, 0.6))):
        ds = ShardDataset(split, template, 64, res, 0, AugmentConfig(enabled=False))
        # every frame of the split: on 8 frames the mean part IoU at 28 px spreads over 0.60-0.66
        b = torch.utils.data.default_collate([ds[i] for i in range(len(ds))])
        v, _ = posed(body, b["rotmat"], b["beta"])
        soft = SoftRenderer(template, res=res, image_size=224, samples=8192)
        out = soft(v, b["cam"])
        hard = SoftRenderer(template, res=res, image_size=224, samples=131072).hard(v, b["cam"], supersample=224 // res)
        fg, part = _ious(out["parts"], hard["I"])
        assert fg >= bounds[0] and part >= bounds[1], (res, fg, part)
        # like with like: the input's block fractions reduce the same footprint
        gfg, gpart = _ious(b["gt_parts"], hard["I"])
        assert gfg > 0.85 and gpart > 0.6, (res, gfg, gpart)  # weak vs full perspective: the rest
