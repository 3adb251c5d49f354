"""The training loop: data, model, discriminators, Adam, checkpoints, resume, loss logs.

Run directory (``output.dir``): ``config.json`` (resolved config), ``losses.csv`` (one
row per logged step: step, epoch, every enabled term, total, disc, seconds),
``ckpt-last.pt`` (model, discriminators, optimisers, step; written atomically every
``checkpoint_every`` steps and at the end) and TensorBoard events under ``tb/`` when
``torch.utils.tensorboard`` is importable.
"""

from __future__ import annotations

import csv
import json
import logging
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mocagen.body.template import Template, load_template
from mocagen.errors import ShardError, require
from mocagen.shards.reader import open_dataset
from mocagen.train.backbone import load_pretrained
from mocagen.train.body_torch import BodyModel
from mocagen.train.config import TrainConfig
from mocagen.train.data import AugmentConfig, ShardDataset
from mocagen.train.losses import TERMS, generator_losses, lsgan_discriminator
from mocagen.train.model import DenseRaC, Discriminators
from mocagen.train.precision import Precision, precision_for, resolve_flag
from mocagen.train.render_torch import SoftRenderer

torch: Any = require("torch", "train", "the DenseRaC trainer")
log = logging.getLogger(__name__)
CKPT_NAME = "ckpt-last.pt"


def pick_device(name: str) -> Any:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def load_run_template(cfg: TrainConfig, split_meta: Any = None) -> Template:
    """The template of ``data.template`` (or the cached default), checked against the shards' hash."""
    t = load_template(cfg.data.template)
    if split_meta is not None and split_meta.shards:
        want = str(split_meta.shards[0].attrs.get("template_hash", ""))
        if want and t.content_hash and want != t.content_hash:
            raise ShardError(
                f"{split_meta.shards[0].path}: template_hash {want[:12]}..., the template loaded "
                f"({cfg.data.template or 'default'}) has {t.content_hash[:12]}...; set data.template to the one used"
            )
    return t


@dataclass
class Parts:
    """Everything a step needs."""

    model: Any
    disc: Any
    body: Any
    renderer: Any
    opt_g: Any
    opt_d: Any
    device: Any
    precision: Precision = field(default_factory=Precision)  # optim.amp, model.channels_last


def build_parts(cfg: TrainConfig, template: Template, image_size: int) -> Parts:
    device = pick_device(cfg.device)
    torch.manual_seed(cfg.optim.seed)
    model = DenseRaC(cfg.model.backbone, cfg.model.iterations, cfg.model.hidden).to(device)
    disc = Discriminators().to(device)
    body = BodyModel(template).to(device)
    r = cfg.render
    renderer = SoftRenderer(template, cfg.data.render_res, image_size, r.samples, r.sigma, r.radius, r.gamma).to(device)
    opt_g = torch.optim.Adam(model.parameters(), lr=cfg.optim.lr_generator)
    opt_d = torch.optim.Adam(disc.parameters(), lr=cfg.optim.lr_discriminator)
    precision = precision_for(cfg, device)
    return Parts(precision.prepare(model), disc, body, renderer, opt_g, opt_d, device, precision)


def train_step(p: Parts, batch: dict[str, Any], cfg: TrainConfig) -> dict[str, float]:
    """One generator step and (with L_adv on) one discriminator step; returns the loss values."""
    batch = {k: v.to(p.device, non_blocking=True) for k, v in batch.items()}
    pred = p.precision.forward(p.model, batch["image"])  # autocast when optim.amp is on; float32 out
    terms = generator_losses(pred, batch, p.body, p.renderer, p.disc, cfg.loss)
    p.opt_g.zero_grad(set_to_none=True)
    p.precision.step(terms["total"], p.opt_g)
    out = {k: float(v.detach()) for k, v in terms.items()}
    if cfg.loss.enabled("adv"):
        real = p.disc(batch["rotmat"], batch["beta"])
        fake = p.disc(pred["rotmat"].detach(), pred["beta"].detach())
        d_loss = lsgan_discriminator(real, fake)
        p.opt_d.zero_grad(set_to_none=True)
        d_loss.backward()
        p.opt_d.step()
        out["disc"] = float(d_loss.detach())
    return out


def save_checkpoint(path: Path, p: Parts, cfg: TrainConfig, step: int, epoch: int, template_hash: str) -> None:
    state = {
        "model": p.model.state_dict(), "disc": p.disc.state_dict(), "opt_g": p.opt_g.state_dict(),
        "opt_d": p.opt_d.state_dict(), "step": step, "epoch": epoch, "config_json": json.dumps(cfg.to_dict()),
        "template_hash": template_hash,
    }  # fmt: skip
    tmp = path.with_name(path.name + ".incomplete")
    torch.save(state, tmp)
    os.replace(tmp, path)


def load_checkpoint(path: str | os.PathLike[str], device: Any = "cpu") -> dict[str, Any]:
    """Tensors and plain values only (``weights_only``): no code runs from the file."""
    try:
        return dict(torch.load(path, map_location=device, weights_only=True))
    except Exception as exc:  # noqa: BLE001 - pickle/zip/runtime errors of a damaged or foreign file
        raise ShardError(
            f"{path}: expected a checkpoint written by 'mocagen train' (tensors only), found an unreadable "
            f"file ({type(exc).__name__})"
        ) from exc


class _Logger:
    def __init__(self, run_dir: Path, columns: list[str], resume: bool) -> None:
        self.path = run_dir / "losses.csv"
        self.columns = ["step", "epoch", *columns, "seconds"]
        new = not (resume and self.path.exists())
        self.fh = open(self.path, "w" if new else "a", newline="")
        self.writer = csv.DictWriter(self.fh, fieldnames=self.columns, extrasaction="ignore")
        if new:
            self.writer.writeheader()
        self.tb = None
        try:
            from torch.utils.tensorboard import SummaryWriter

            self.tb = SummaryWriter(str(run_dir / "tb"))
        except Exception:  # noqa: BLE001 - tensorboard is optional
            self.tb = None

    def write(self, row: dict[str, Any]) -> None:
        self.writer.writerow(row)
        self.fh.flush()
        if self.tb is not None:
            for k, v in row.items():
                if k not in ("step", "epoch", "seconds"):
                    self.tb.add_scalar(f"loss/{k}", v, row["step"])

    def close(self) -> None:
        self.fh.close()
        if self.tb is not None:
            self.tb.close()


def make_loader(cfg: TrainConfig, template: Template, split_name: str, augment: AugmentConfig | None,
                shuffle: bool) -> tuple[Any, ShardDataset]:  # fmt: skip
    split = open_dataset(cfg.data.dataset)[split_name]
    ds = ShardDataset(split, template, cfg.data.input_res, cfg.data.render_res, cfg.data.correspondences,
                      augment, seed=cfg.optim.seed)  # fmt: skip
    gen = torch.Generator().manual_seed(cfg.optim.seed)
    loader = torch.utils.data.DataLoader(ds, batch_size=min(cfg.data.batch_size, len(ds)), shuffle=shuffle,
                                         drop_last=shuffle, num_workers=cfg.data.workers, generator=gen,
                                         persistent_workers=False,
                                         pin_memory=resolve_flag(cfg.data.pin_memory, pick_device(cfg.device)))  # fmt: skip
    return loader, ds


def train(cfg: TrainConfig, resume: bool = False, progress: Callable[[int, dict[str, float]], None] | None = None) -> Path:
    """Train per ``cfg``; returns the checkpoint path. ``progress(step, losses)`` is called every step."""
    run_dir = Path(cfg.output.dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    split = open_dataset(cfg.data.dataset)[cfg.data.split]
    template = load_run_template(cfg, split)
    loader, ds = make_loader(cfg, template, cfg.data.split, cfg.augment, shuffle=True)
    p = build_parts(cfg, template, split.image_size[1])
    ckpt = run_dir / CKPT_NAME
    step = epoch = 0
    if resume and ckpt.exists():
        state = load_checkpoint(ckpt, p.device)
        for key, obj in (("model", p.model), ("disc", p.disc), ("opt_g", p.opt_g), ("opt_d", p.opt_d)):
            obj.load_state_dict(state[key])
        step, epoch = int(state["step"]), int(state["epoch"])
        log.info("resumed %s at step %d", ckpt, step)
    elif (weights := load_pretrained(p.model.backbone, cfg.model.backbone, cfg.model.pretrained)) is not None:
        log.info("backbone initialised from %s", weights)
    (run_dir / "config.json").write_text(json.dumps(cfg.to_dict(), indent=1))
    total_steps = cfg.optim.steps if cfg.optim.steps is not None else cfg.optim.epochs * len(loader)
    columns = [t for t in TERMS if cfg.loss.enabled(t)] + ["total"] + (["disc"] if cfg.loss.enabled("adv") else [])
    logger = _Logger(run_dir, columns, resume)
    t0 = time.perf_counter()
    p.model.train()
    try:
        while step < total_steps:
            ds.epoch = epoch
            for batch in loader:
                if step >= total_steps:
                    break
                losses = train_step(p, batch, cfg)
                step += 1
                if progress is not None:
                    progress(step, losses)
                if step % cfg.output.log_every == 0 or step == total_steps:
                    logger.write({"step": step, "epoch": epoch, **losses, "seconds": round(time.perf_counter() - t0, 3)})
                if step % cfg.output.checkpoint_every == 0:
                    save_checkpoint(ckpt, p, cfg, step, epoch, template.content_hash)
            epoch += 1
    finally:
        logger.close()
    save_checkpoint(ckpt, p, cfg, step, epoch, template.content_hash)
    return ckpt
