"""Paper-scale switches on CPU: model.pretrained from a local state dict (never the network),
bf16 / fp16 autocast against float32 on a fixed batch, channels-last, pinned memory."""

from __future__ import annotations

import copy

import pytest
import torch

from mocagen.errors import RecipeError
from mocagen.train.backbone import IMAGENET_FILES, build_backbone, load_pretrained
from mocagen.train.config import load_config
from mocagen.train.losses import generator_losses
from mocagen.train.precision import Precision, resolve_amp, resolve_flag


def _torchvision_file(path, name, seed):
    """A random backbone's state dict saved as torchvision's files are: with ``fc.*`` and
    without ``num_batches_tracked`` (torchvision's resnet50-0676ba61.pth has none)."""
    torch.manual_seed(seed)
    net = build_backbone(name)
    state = {k: v for k, v in net.state_dict().items() if not k.endswith("num_batches_tracked")}
    state["fc.weight"], state["fc.bias"] = torch.randn(1000, net.feature_dim), torch.randn(1000)
    torch.save(state, path)
    return state


def test_pretrained_path_loads_every_tensor(tmp_path):
    src = _torchvision_file(tmp_path / "r18.pth", "resnet18", seed=1)
    torch.manual_seed(2)
    net = build_backbone("resnet18")
    assert not torch.equal(net.conv1.weight, src["conv1.weight"])
    assert load_pretrained(net, "resnet18", str(tmp_path / "r18.pth")) == tmp_path / "r18.pth"
    own = net.state_dict()
    loaded = [k for k in own if not k.endswith("num_batches_tracked")]
    assert len(loaded) == 100  # resnet18: 20 convs, 20 batch norms x (weight, bias, mean, var)
    for k in loaded:
        assert torch.equal(own[k], src[k]), k
    assert load_pretrained(net, "resnet18", "none") is None


def test_pretrained_errors_are_one_line(tmp_path):
    _torchvision_file(tmp_path / "r18.pth", "resnet18", seed=1)
    net = build_backbone("resnet50")
    with pytest.raises(RecipeError) as e:
        load_pretrained(net, "resnet50", str(tmp_path / "r18.pth"))
    msg = str(e.value)
    assert "\n" not in msg and "r18.pth: model.pretrained: expected the 265 tensors of a resnet50 backbone" in msg
    assert "missing (e.g. 'layer1.0.conv3.weight')" in msg and "of another shape (e.g. 'layer1.0.conv1.weight': file (64, 64, 3, 3), model (64, 64, 1, 1))" in msg
    with pytest.raises(RecipeError, match=r"model.pretrained: '.*nope.pth': no such file; expected none, imagenet or a state dict file$"):
        load_pretrained(net, "resnet50", str(tmp_path / "nope.pth"))
    (tmp_path / "junk.pth").write_bytes(b"not a zip")
    with pytest.raises(RecipeError, match=r"junk.pth: model.pretrained: expected a torch state dict of tensors, found an unreadable file"):
        load_pretrained(net, "resnet50", str(tmp_path / "junk.pth"))


def test_pretrained_imagenet_only_from_the_hub_cache(tmp_path, monkeypatch):
    monkeypatch.setattr(torch.hub, "get_dir", lambda: str(tmp_path))
    net = build_backbone("resnet18")
    with pytest.raises(RecipeError, match=r"imagenet: torchvision's resnet18 weights are not in .*checkpoints \(expected resnet18-f37072fd.pth\); mocagen never downloads"):
        load_pretrained(net, "resnet18", "imagenet")
    with pytest.raises(RecipeError, match=r"ImageNet weights exist for \['resnet18', 'resnet50'\], not model.backbone 'tiny'"):
        load_pretrained(build_backbone("tiny"), "tiny", "imagenet")
    (tmp_path / "checkpoints").mkdir()
    src = _torchvision_file(tmp_path / "checkpoints" / IMAGENET_FILES["resnet18"][0], "resnet18", seed=3)
    assert load_pretrained(net, "resnet18", "imagenet").name == "resnet18-f37072fd.pth"
    assert torch.equal(net.layer4[1].bn2.running_var, src["layer4.1.bn2.running_var"])


def _overrides(ds, tpl, out, backbone="tiny"):
    return {
        "data.dataset": str(ds), "data.template": str(tpl), "data.batch_size": 8, "data.input_res": 64,
        "data.render_res": 32, "data.correspondences": 64, "model.backbone": backbone, "model.hidden": 256,
        "render.samples": 2048, "render.radius": 1, "render.sigma": 0.5, "output.dir": str(out), "device": "cpu",
    }  # fmt: skip


def test_train_starts_from_pretrained_file_not_on_resume(fake_dataset, template_file, synth_template, tmp_path):
    from mocagen.train.trainer import load_checkpoint, train

    torch.manual_seed(5)
    net = build_backbone("tiny")
    torch.save(net.state_dict(), tmp_path / "tiny.pt")
    o = {**_overrides(fake_dataset, template_file, tmp_path / "run"), "optim.steps": 0, "model.pretrained": str(tmp_path / "tiny.pt")}
    state = load_checkpoint(train(load_config(None, o)))
    for k, v in net.state_dict().items():
        assert torch.equal(state["model"][f"backbone.{k}"], v), k
    # a resumed run keeps its checkpoint's weights and does not need the file any more
    (tmp_path / "tiny.pt").unlink()
    o["optim.steps"] = 1
    state = load_checkpoint(train(load_config(None, o), resume=True))
    assert state["step"] == 1


def test_config_keys_and_auto_on_cpu(tmp_path):
    cfg = load_config(None)
    assert (cfg.optim.amp, cfg.model.channels_last, cfg.data.pin_memory, cfg.model.pretrained) == ("auto", "auto", "auto", "none")
    assert resolve_amp("auto", "cpu") == "off" and resolve_amp("bf16", "cpu") == "bf16"
    assert resolve_flag("auto", "cpu") is False and resolve_flag(True, "cpu") is True
    p = tmp_path / "c.yaml"
    p.write_text("optim:\n  amp: bf61\n")
    with pytest.raises(RecipeError, match=r"c.yaml: optim.amp: expected 'auto' or 'off' or 'bf16' or 'fp16', found 'bf61'. did you mean 'bf16'\?"):
        load_config(p)
    cfg = load_config(None, {"data.pin_memory": True, "model.channels_last": False})
    assert cfg.data.pin_memory is True and cfg.model.channels_last is False
    moca = load_config("recipes/train-moca.yaml")
    assert (moca.model.backbone, moca.model.pretrained, moca.data.batch_size) == ("resnet50", "imagenet", 128)
    assert (moca.optim.lr_generator, moca.optim.lr_discriminator, moca.optim.epochs) == (1e-5, 1e-4, 30)
    assert moca.data.dataset == "out/moca"  # recipes/full.yaml's output.dir


def _fixed_batch_parts(fake_dataset, template_file, synth_template, tmp_path, backbone, **extra):
    from mocagen.train.trainer import build_parts, make_loader

    cfg = load_config(None, {**_overrides(fake_dataset, template_file, tmp_path, backbone), **extra})
    loader, _ = make_loader(cfg, synth_template, "train", None, shuffle=False)
    batch = next(iter(loader))
    p = build_parts(cfg, synth_template, 64)
    for m in p.model.modules():  # dropout off: both runs see the same network
        if isinstance(m, torch.nn.Dropout):
            m.p = 0.0
    # The regressor starts at the mean pose (decoder gain 0.01): widen it so the losses depend on the features.
    torch.manual_seed(1)
    torch.nn.init.xavier_uniform_(p.model.regressor.dec.weight, gain=0.3)
    return cfg, batch, p


def _loss(p, batch, cfg, precision):
    """Losses on the fixed batch in training mode (batch statistics, dropout off), no update."""
    p.model.train()
    with torch.no_grad():
        pred = precision.forward(p.model, batch["image"])
        return {k: float(v) for k, v in generator_losses(pred, batch, p.body, p.renderer, p.disc, cfg.loss).items()}


def _step_effect(p, batch, cfg, precision, lr=1e-5):
    """Loss (float32) after one train_step from the same start, and the parameter change."""
    from mocagen.train.trainer import train_step

    model0, disc0 = copy.deepcopy(p.model.state_dict()), copy.deepcopy(p.disc.state_dict())
    p.opt_g = torch.optim.Adam(p.model.parameters(), lr=lr)
    p.opt_d = torch.optim.Adam(p.disc.parameters(), lr=lr)
    p.precision = precision
    p.model.train()
    train_step(p, batch, cfg)
    after = _loss(p, batch, cfg, Precision("off"))["total"]
    delta = torch.cat([(q.detach() - model0[n]).double().flatten() for n, q in p.model.named_parameters()])
    p.model.load_state_dict(model0)
    p.disc.load_state_dict(disc0)
    return after, delta


@pytest.mark.parametrize("backbone", ["tiny", "resnet18", "resnet50"])
def test_bf16_forward_losses_match_float32(fake_dataset, template_file, synth_template, tmp_path, backbone):
    torch.manual_seed(0)
    cfg, batch, p = _fixed_batch_parts(fake_dataset, template_file, synth_template, tmp_path, backbone)
    ref, bf = _loss(p, batch, cfg, Precision("off")), _loss(p, batch, cfg, Precision("bf16"))
    rel = {k: abs(bf[k] - ref[k]) / abs(ref[k]) for k in ref}
    # Measured (64 px, batch 8): total 3e-4 (tiny), 1e-3 (resnet18), 6e-3 (resnet50); each term <= 2.3e-2.
    assert 1e-7 < rel["total"] < 2e-2, rel  # > 0: bf16 really ran
    assert max(rel.values()) < 5e-2, rel


def test_bf16_forward_with_part_stats_matches_float32(fake_dataset, template_file, synth_template, tmp_path):
    """model.part_stats under autocast: the statistics are computed in float32 whatever the
    autocast dtype, only their 2 FC run in bf16."""
    torch.manual_seed(0)
    cfg, batch, p = _fixed_batch_parts(fake_dataset, template_file, synth_template, tmp_path, "tiny",
                                       **{"model.part_stats": True, "model.encoding": "onehot"})  # fmt: skip
    torch.nn.init.normal_(p.model.shape_head.weight, std=0.05)  # zero at the start: make it count
    ref, bf = _loss(p, batch, cfg, Precision("off")), _loss(p, batch, cfg, Precision("bf16"))
    rel = {k: abs(bf[k] - ref[k]) / abs(ref[k]) for k in ref}
    assert 1e-7 < rel["total"] < 2e-2, rel
    assert max(rel.values()) < 5e-2, rel


def test_bf16_eval_forward_with_two_pose_readers_matches_float32(fake_dataset, template_file, synth_template, tmp_path):
    """model.pose_reader: mean in eval mode under autocast: the two readers' rotations are averaged by an
    SVD in float32, and come out within a degree of the float32 forward."""
    torch.manual_seed(0)
    cfg, batch, p = _fixed_batch_parts(fake_dataset, template_file, synth_template, tmp_path, "tiny",
                                       **{"model.part_stats": True, "model.pose_reader": "mean",
                                          "model.encoding": "onehot"})  # fmt: skip
    torch.nn.init.normal_(p.model.stats_pose[-1].weight, std=0.05)  # zero at the start: make it count
    p.model.eval()
    with torch.no_grad():
        ref, bf = Precision("off").forward(p.model, batch["image"]), Precision("bf16").forward(p.model, batch["image"])
    assert ref["rotmat"].dtype == bf["rotmat"].dtype == torch.float32
    cos = ((ref["rotmat"].transpose(-1, -2) @ bf["rotmat"]).diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2
    worst = float(torch.rad2deg(torch.arccos(cos.clamp(-1, 1))).max())
    assert 1e-4 < worst < 1.0, worst  # > 0: bf16 really ran


@pytest.mark.parametrize("backbone", ["tiny", "resnet18"])
def test_bf16_training_step_matches_float32(fake_dataset, template_file, synth_template, tmp_path, backbone):
    """One step (Adam, lr 1e-5) from the same start lowers the float32 loss by the same amount and
    moves the parameters the same way. (ResNet-50 is left out: at 64 px its random-init
    gradient is chaotic, in float32 too: 1e-3 noise on the input drops the gradient's
    cosine to ~0.6.)"""
    torch.manual_seed(0)
    cfg, batch, p = _fixed_batch_parts(fake_dataset, template_file, synth_template, tmp_path, backbone)
    before = _loss(p, batch, cfg, Precision("off"))["total"]
    after32, d32 = _step_effect(p, batch, cfg, Precision("off"))
    after16, d16 = _step_effect(p, batch, cfg, Precision("bf16"))
    cos = float(torch.nn.functional.cosine_similarity(d32, d16, 0))
    assert after32 < before and after16 < before, (before, after32, after16)
    # measured: loss decrease 0.0857 vs 0.0857 (tiny), 1.219 vs 1.241 (resnet18)
    assert abs((before - after16) - (before - after32)) < 0.1 * (before - after32), (before, after32, after16)
    # Adam's first step is lr g / |g| per element: elements with a near-zero gradient flip sign
    # under any rounding, so the update's cosine is below 1 (measured 0.97 tiny, 0.84 resnet18).
    assert cos > 0.75 and abs(float(d16.norm() / d32.norm()) - 1) < 0.02, cos


def test_fp16_grad_scaler_skips_overflow_then_matches(fake_dataset, template_file, synth_template, tmp_path):
    torch.manual_seed(0)
    cfg, batch, p = _fixed_batch_parts(fake_dataset, template_file, synth_template, tmp_path, "tiny")
    before = _loss(p, batch, cfg, Precision("off"))["total"]
    # A scale that overflows: the step is skipped (no parameter moves) and the scale halves.
    prec = Precision("fp16", "cpu", init_scale=2.0**120)
    _, delta = _step_effect(p, batch, cfg, prec)
    assert float(delta.abs().max()) == 0.0 and prec.scaler.get_scale() == 2.0**119
    after32, d32 = _step_effect(p, batch, cfg, Precision("off"))
    prec = Precision("fp16", "cpu", init_scale=2.0**8)
    after16, d16 = _step_effect(p, batch, cfg, prec)
    assert prec.scaler.get_scale() == 2.0**8  # no overflow, step taken
    assert abs((before - after16) - (before - after32)) < 0.1 * (before - after32), (before, after32, after16)
    assert float(torch.nn.functional.cosine_similarity(d32, d16, 0)) > 0.9


def test_channels_last_same_output(fake_dataset, template_file, synth_template, tmp_path):
    torch.manual_seed(0)
    cfg, batch, p = _fixed_batch_parts(fake_dataset, template_file, synth_template, tmp_path, "resnet18")
    p.model.eval()
    ref = Precision("off").forward(p.model, batch["image"])
    prec = Precision("off", "cpu", channels_last=True)
    model = prec.prepare(p.model)
    assert model.backbone.conv1.weight.is_contiguous(memory_format=torch.channels_last)
    out = prec.forward(model, batch["image"])
    for k in ref:
        torch.testing.assert_close(out[k], ref[k], rtol=1e-4, atol=1e-5)


def test_pin_memory_follows_config(fake_dataset, template_file, synth_template, tmp_path):
    from mocagen.train.trainer import make_loader

    o = _overrides(fake_dataset, template_file, tmp_path)
    loader, _ = make_loader(load_config(None, o), synth_template, "test", None, shuffle=False)
    assert loader.pin_memory is False  # auto on CPU
    loader, _ = make_loader(load_config(None, {**o, "data.pin_memory": True}), synth_template, "test", None, shuffle=False)
    assert loader.pin_memory is True


def test_step_bench_reports_samples_per_s(template):  # noqa: ARG001 - needs the cached real template
    from mocagen.bench.train import run_step_bench

    r = run_step_bench("tiny", 2, 64, 16, 1, "cpu")
    assert (r["amp"], r["channels_last"], r["batch"]) == ("off", False, 2)
    assert r["samples_per_s"] == pytest.approx(2000.0 / r["train_step_ms"], rel=0.01, abs=0.006)
    # the figures are timings: their order and ratios belong to benchmarks, not to this test
    assert min(r["forward_ms"], r["forward_backward_ms"], r["render_and_compare_share"]) > 0


def test_device_bench_build_part_records_a_failure():
    from mocagen.bench.device import build_figures

    out = build_figures("99", 1, 60)  # no machine has 100 EGL devices: the GL child fails, the part says why
    assert out["platform"] == "egl" and out["egl_device"] == "99" and "result" not in out
    assert "\n" not in out["error"] and ("MOCAGEN_EGL_DEVICE='99'" in out["error"] or "libEGL" in out["error"]), out
