"""``mocagen bench train [--json]``: forward / backward time per batch of the DenseRaC
trainer and the render-and-compare share of it (paper: 15 ms forward, ~130 ms backward of
which ~55 ms render-and-compare, batch 128 on a V100).

Inputs are synthetic tensors of the real shapes (IUV images, part masks, dense
correspondences); the template is the cached one. Times are medians over ``--repeat`` runs
after one warm-up.

With a dataset (``--data DIR``, default ``out/smoke`` when it exists) it also times the data
loader (``ShardDataset`` with the default augmentations, shuffled, ``--workers`` processes):
``loader_samples_per_s`` over ``--loader-batches`` batches after one warm-up, next to
``step_samples_per_s`` of full training steps (``trainer.train_step``: generator and
discriminator updates) on batches from it, and their ratio.
"""

from __future__ import annotations

import json
import statistics
import time
from collections.abc import Callable
from typing import Any

import click


def _batch(torch: Any, template: Any, B: int, res: int, render_res: int, ncorr: int) -> dict[str, Any]:
    g = torch.Generator().manual_seed(0)
    F = len(template.faces)
    faces = torch.as_tensor(template.faces.astype("int64"))
    gt = torch.softmax(torch.randn(B, 25, render_res, render_res, generator=g) * 3, 1)
    rot = torch.eye(3).expand(B, 58, 3, 3).clone()
    bary = torch.rand(B, ncorr, 3, generator=g)
    return {
        "image": torch.rand(B, 3, res, res, generator=g), "gt_parts": gt, "rotmat": rot,
        "beta": torch.zeros(B, 50), "cam": torch.tensor([0.9, 0.0, 0.0]).expand(B, 3).clone(),
        "joints3d": torch.zeros(B, 58, 3), "joints2d": torch.zeros(B, 58, 2), "vis": torch.ones(B, 58),
        "has_smpl": torch.ones(B), "has_3d": torch.ones(B),
        "corr_tri": faces[torch.randint(0, F, (B, ncorr), generator=g)], "corr_bary": bary / bary.sum(-1, keepdim=True),
        "corr_xy": torch.rand(B, ncorr, 2, generator=g) * 2 - 1, "corr_w": torch.ones(B, ncorr),
    }  # fmt: skip


def _time(fn: Any, repeat: int, sync: Any) -> float:
    fn()
    sync()
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        sync()
        out.append(time.perf_counter() - t0)
    return statistics.median(out) * 1000.0


def run_loader_bench(data: str, batch: int, res: int, render_res: int, workers: int, batches: int, cfg: Any,
                     parts: Any, template: Any, repeat: int, run: int = 1) -> dict[str, Any]:  # fmt: skip
    """Loader samples/s and the training step rate on its batches (see the module docstring)."""
    from mocagen.errors import require
    from mocagen.shards.reader import open_dataset
    from mocagen.train.data import AugmentConfig, ChunkRunSampler, ShardDataset
    from mocagen.train.trainer import train_step

    torch = require("torch", "train", "mocagen bench train")
    split = open_dataset(data)[cfg.data.split]
    ds = ShardDataset(split, template, res, render_res, cfg.data.correspondences, AugmentConfig(), seed=0)
    B = min(batch, len(ds))
    order: dict[str, Any] = {"shuffle": True, "generator": torch.Generator().manual_seed(0)}
    if run > 1:
        order = {"sampler": ChunkRunSampler(ds, run, seed=0)}
    loader = torch.utils.data.DataLoader(ds, batch_size=B, drop_last=True, num_workers=workers, **order)

    def batches_of() -> Any:
        while True:
            ds.epoch += 1
            yield from loader

    it = batches_of()
    first = next(it)  # warm-up: worker start, file handles
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(batches):
        next(it)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    del it
    step_cfg = cfg
    times = []
    train_step(parts, first, step_cfg)  # warm-up
    for _ in range(repeat):
        t = time.perf_counter()
        train_step(parts, first, step_cfg)
        times.append(time.perf_counter() - t)
    step_s = statistics.median(times)
    loader_rate = batches * B / wall
    return {
        "data": str(data), "loader_workers": workers, "loader_run": run, "loader_batch": B, "loader_samples_per_s": round(loader_rate, 1),
        "loader_cpu_ms_per_sample": round(cpu * 1000 / (batches * B), 2) if workers == 0 else None,
        "train_step_ms": round(step_s * 1000, 1), "step_samples_per_s": round(B / step_s, 1),
        "loader_vs_step": round(loader_rate * step_s / B, 2),
    }  # fmt: skip


def _render_and_compare(p: Any, b: dict[str, Any], pred: dict[str, Any]) -> Callable[[], None]:
    """Body model + soft renderer + L_msk + L_rpj, forward and backward, from a fixed prediction."""
    from mocagen.train.losses import mask_loss, posed, reprojection_loss

    pred0 = {k: v.detach().requires_grad_(True) for k, v in pred.items()}

    def run() -> None:
        v, j = posed(p.body, pred0["rotmat"], pred0["beta"])
        loss = mask_loss(p.renderer(v, pred0["cam"])["parts"], b["gt_parts"]) + reprojection_loss(v, j, pred0["cam"], b)
        loss.backward()

    return run


def run_bench(backbone: str, batch: int, res: int, render_res: int, repeat: int, device: str,
              samples: int | None = None, data: str | None = None, workers: int = 0,
              loader_batches: int = 8, run: int = 1) -> dict[str, Any]:  # fmt: skip
    from mocagen.body.template import load_template
    from mocagen.errors import require

    torch = require("torch", "train", "mocagen bench train")
    from mocagen.train.config import load_config
    from mocagen.train.losses import generator_losses
    from mocagen.train.trainer import build_parts

    template = load_template()
    overrides: dict[str, Any] = {"model.backbone": backbone, "data.render_res": render_res, "device": device}
    if samples is not None:
        overrides["render.samples"] = samples
    cfg = load_config(None, overrides)
    image_size = res
    if data is not None:
        from mocagen.shards.reader import open_dataset

        image_size = open_dataset(data)[cfg.data.split].image_size[1]
    p = build_parts(cfg, template, image_size)
    b = {k: v.to(p.device) for k, v in _batch(torch, template, batch, res, render_res, 256).items()}
    sync = torch.cuda.synchronize if p.device.type == "cuda" else (lambda: None)

    def forward() -> Any:
        with torch.no_grad():
            return p.model(b["image"])

    def step() -> None:
        pred = p.model(b["image"])
        generator_losses(pred, b, p.body, p.renderer, p.disc, cfg.loss)["total"].backward()

    render_and_compare = _render_and_compare(p, b, forward())

    t_fwd = _time(forward, repeat, sync)
    t_step = _time(step, repeat, sync)
    t_rac = _time(render_and_compare, repeat, sync)
    loader = {} if data is None else run_loader_bench(data, batch, res, render_res, workers, loader_batches, cfg, p,
                                                      template, repeat, run)  # fmt: skip
    return {
        "device": str(p.device), "threads": torch.get_num_threads(), "backbone": backbone, "batch": batch,
        "input_res": res, "render_res": render_res, "render_samples": cfg.render.samples,
        "forward_ms": round(t_fwd, 1), "forward_backward_ms": round(t_step, 1),
        "backward_ms_est": round(t_step - t_fwd, 1), "render_and_compare_ms": round(t_rac, 1),
        "render_and_compare_share": round(t_rac / t_step, 3), "ms_per_frame": round(t_step / batch, 2),
        "samples_per_s": round(batch * 1000.0 / t_step, 1), **loader,
    }  # fmt: skip


@click.command("bench")
@click.option("--backbone", default="resnet50", show_default=True, type=click.Choice(["resnet50", "resnet18", "tiny"]))
@click.option("--batch", type=click.IntRange(min=1), default=16, show_default=True, help="Batch size (the paper: 128).")
@click.option("--res", default=224, show_default=True, help="Input side, px.")
@click.option("--render-res", default=56, show_default=True)
@click.option("--repeat", default=3, show_default=True)
@click.option("--device", default="auto", show_default=True)
@click.option("--samples", type=click.IntRange(min=1), default=None, help="Soft-renderer surface samples (default: the config's).")
@click.option("--data", type=click.Path(file_okay=False), default=None,
              help="Dataset for the loader timing (default: out/smoke when it exists; none: no loader timing).")
@click.option("--workers", default=0, show_default=True, help="DataLoader worker processes of the loader timing.")
@click.option("--loader-batches", default=8, show_default=True)
@click.option("--run", default=1, show_default=True,
              help="Loader order: 1 = plain shuffle; N = random runs of N consecutive frames (ChunkRunSampler).")
@click.option("--json", "as_json", is_flag=True)
def bench(backbone: str, batch: int, res: int, render_res: int, repeat: int, device: str, samples: int | None,
          data: str | None, workers: int, loader_batches: int, run: int, as_json: bool) -> None:  # fmt: skip
    """Trainer forward/backward per batch, the render-and-compare share, and the loader's rate."""
    from pathlib import Path

    from mocagen.report.jsonout import JsonOutput

    if data is None and (Path("out/smoke") / "manifest.json").is_file():
        data = "out/smoke"
    with JsonOutput(as_json):  # library prints go to stderr
        r = run_bench(backbone, batch, res, render_res, repeat, device, samples, data, workers, loader_batches, run)
    if as_json:
        click.echo(json.dumps(r))
        return
    for k, v in r.items():
        click.echo(f"  {k:28s} {v}")


def run_step_bench(backbone: str, batch: int, res: int, render_res: int, repeat: int, device: str,
                   amp: str = "off", channels_last: str | bool = "auto") -> dict[str, Any]:  # fmt: skip
    """Samples/s of the trainer's whole step with its precision settings (``optim.amp``,
    ``model.channels_last``): median ms of the forward (no grad), forward + backward of the
    generator loss, one ``train_step`` (generator + discriminator updates, Adam) and
    render-and-compare (float32, as in training), on synthetic inputs of the real shapes."""
    from mocagen.body.template import load_template
    from mocagen.errors import require

    torch = require("torch", "train", "mocagen bench device")
    from mocagen.train.config import load_config
    from mocagen.train.losses import generator_losses
    from mocagen.train.trainer import build_parts, train_step

    template = load_template()
    cfg = load_config(None, {"model.backbone": backbone, "data.render_res": render_res, "data.input_res": res,
                             "device": device, "optim.amp": amp, "model.channels_last": channels_last})  # fmt: skip
    p = build_parts(cfg, template, res)
    b = {k: v.to(p.device) for k, v in _batch(torch, template, batch, res, render_res, cfg.data.correspondences).items()}
    cuda = p.device.type == "cuda"
    sync = torch.cuda.synchronize if cuda else (lambda: None)
    if cuda:
        torch.backends.cudnn.benchmark = True
        torch.cuda.reset_peak_memory_stats(p.device)

    def forward() -> Any:
        with torch.no_grad():
            return p.precision.forward(p.model, b["image"])

    def forward_backward() -> None:
        loss = generator_losses(p.precision.forward(p.model, b["image"]), b, p.body, p.renderer, p.disc, cfg.loss)["total"]
        (loss if p.precision.scaler is None else p.precision.scaler.scale(loss)).backward()
        p.model.zero_grad(set_to_none=True)

    render_and_compare = _render_and_compare(p, b, forward())

    t_fwd = _time(forward, repeat, sync)
    t_fb = _time(forward_backward, repeat, sync)
    t_step = _time(lambda: train_step(p, b, cfg), repeat, sync)
    t_rac = _time(render_and_compare, repeat, sync)
    out = {
        **p.precision.describe(), "batch": batch, "forward_ms": round(t_fwd, 1),
        "forward_backward_ms": round(t_fb, 1), "backward_ms_est": round(t_fb - t_fwd, 1),
        "train_step_ms": round(t_step, 1), "samples_per_s": round(batch * 1000.0 / t_step, 2),
        "render_and_compare_ms": round(t_rac, 1), "render_and_compare_share": round(t_rac / t_fb, 3),
    }  # fmt: skip
    if cuda:
        out["max_memory_mb"] = round(torch.cuda.max_memory_allocated(p.device) / 2**20)
    return out
