"""The training loop: data, model, discriminators, Adam, checkpoints, resume, loss logs.

Run directory (``output.dir``): ``config.json`` (resolved config), ``losses.csv`` (one
row per logged step: step, epoch, every enabled term, total, disc, seconds),
``ckpt-last.pt`` (model, discriminators, optimisers, step; written every
``checkpoint_every`` steps and at the end; ``--resume`` continues from it), the learning
curve's ``ckpt-STEP.pt`` (``STEP`` zero-padded to 7 digits; model and discriminators,
no optimiser state) before the first step, every ``checkpoint_every`` steps and at the
end, of which ``output.keep`` keeps the newest K besides step 0 (None: all), and
TensorBoard events under ``tb/`` when ``torch.utils.tensorboard`` is importable. Every
checkpoint is written atomically: a temporary file in the run directory, fsync, rename,
fsync of the directory.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import os
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mocagen.body.template import Template, load_template
from mocagen.errors import InputFileError, RecipeError, ShardError, first_line, require
from mocagen.files import atomic_path, json_loads, not_a_file, special_files, write_atomic
from mocagen.shards.reader import open_dataset
from mocagen.train.backbone import load_pretrained
from mocagen.train.body_torch import BodyModel
from mocagen.train.config import TrainConfig
from mocagen.train.corrupt import CorruptionParams
from mocagen.train.data import AugmentConfig, ShardDataset, worker_errors
from mocagen.train.losses import TERMS, generator_losses, lsgan_discriminator
from mocagen.train.model import DenseRaC, Discriminators
from mocagen.train.precision import Precision, precision_for, resolve_flag
from mocagen.train.render_torch import SoftRenderer

torch: Any = require("torch", "train", "the DenseRaC trainer")
log = logging.getLogger(__name__)
CKPT_NAME = "ckpt-last.pt"
STEP_CKPT = re.compile(r"ckpt-(\d+)\.pt")


def step_checkpoint_name(step: int) -> str:
    return f"ckpt-{step:07d}.pt"


def step_checkpoints(run_dir: str | os.PathLike[str]) -> list[tuple[int, Path]]:
    """The run's ``ckpt-STEP.pt`` files as (step, path), by step."""
    found = [(int(m.group(1)), p) for p in Path(run_dir).iterdir() if (m := STEP_CKPT.fullmatch(p.name))]
    return sorted(found)


def prune_step_checkpoints(run_dir: Path, keep: int | None) -> list[Path]:
    """Delete all but the newest ``keep`` step checkpoints (step 0 is always kept); returns the deleted."""
    if keep is None:
        return []
    later = [p for s, p in step_checkpoints(run_dir) if s > 0]
    doomed = later[: max(len(later) - keep, 0)]
    for p in doomed:
        p.unlink()
    return doomed


def pick_device(name: str) -> Any:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        dev = torch.device(name)
    except RuntimeError:
        raise RecipeError(f"device: expected auto, cpu, cuda, cuda:N or mps, found {name!r}") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise RecipeError(f"device: {name!r}, but this torch sees no CUDA GPU; use device: auto or cpu") from None
    if dev.type == "cuda" and dev.index is not None and dev.index >= torch.cuda.device_count():
        raise RecipeError(f"device: {name!r}, but this machine has {torch.cuda.device_count()} CUDA GPU(s)") from None
    if dev.type == "mps" and not (hasattr(torch.backends, "mps") and torch.backends.mps.is_available()):
        raise RecipeError(f"device: {name!r}, but this torch has no MPS device; use device: auto or cpu") from None
    return dev


# keys a resumed run may change: how long, where and on what it runs, not what it learns
RESUME_MAY_CHANGE = ("optim.steps", "optim.epochs", "output.", "data.dataset", "data.workers", "data.pin_memory", "device")


def _flat(d: Any, prefix: str = "") -> dict[str, Any]:
    if not isinstance(d, dict):
        return {prefix[:-1]: d}
    out: dict[str, Any] = {}
    for k, v in d.items():
        out.update(_flat(v, f"{prefix}{k}."))
    return out


def config_change(trained: dict[str, Any], now: dict[str, Any]) -> str | None:
    """The first key (dotted) whose value ``now`` differs from the checkpoint's config,
    outside RESUME_MAY_CHANGE, as ``KEY: OLD -> NEW``; None when none does. A key that the
    checkpoint's trainer did not have counts as its default, which trains as that trainer did."""
    a, b = {**_flat(json.loads(json.dumps(TrainConfig().to_dict()))), **_flat(trained)}, _flat(now)
    for key in sorted(set(a) | set(b)):
        if key.startswith(RESUME_MAY_CHANGE) or a.get(key) == b.get(key):
            continue
        return f"{key}: {a.get(key, '(absent)')!r} -> {b.get(key, '(absent)')!r}"
    return None


def load_run_template(cfg: TrainConfig, split_meta: Any = None) -> Template:
    """The template of ``data.template`` (or the cached default), checked against the shards'
    hash and atlas version (one layout of U, V in the shards, the template's)."""
    t = load_template(cfg.data.template)
    if split_meta is not None and split_meta.shards:
        version = split_meta.atlas_version  # ShardError when the shards mix versions
        if version != t.atlas_version:
            raise ShardError(
                f"{split_meta.shards[0].path}: atlas_version {version}, the template loaded "
                f"({cfg.data.template or 'default'}) has atlas version {t.atlas_version}; "
                "set data.template to the one used or rebuild the dataset"
            )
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
    model = DenseRaC.from_config(cfg.model).to(device)
    disc = Discriminators().to(device)
    body = BodyModel(template).to(device)
    r = cfg.render
    renderer = SoftRenderer(template, cfg.data.render_res, image_size, r.samples, r.sigma, r.radius, r.gamma,
                            kernel=r.kernel, ramp=r.ramp).to(device)  # fmt: skip
    o = cfg.optim
    adam = torch.optim.AdamW if o.weight_decay > 0 else torch.optim.Adam
    extra = {"weight_decay": o.weight_decay} if o.weight_decay > 0 else {}
    opt_g = adam(model.parameters(), lr=o.lr_generator, **extra)
    opt_d = torch.optim.Adam(disc.parameters(), lr=o.lr_discriminator)
    if o.schedule not in ("constant", "cosine"):
        raise ValueError(f"optim.schedule: expected constant or cosine, found {o.schedule!r}")
    precision = precision_for(cfg, device)
    return Parts(precision.prepare(model), disc, body, renderer, opt_g, opt_d, device, precision)


def lr_factor(step: int, total: int, schedule: str, warmup: int) -> float:
    """Learning-rate multiplier at ``step`` (0-based) of ``total``: linear warm-up over
    ``warmup`` steps, then 1 (``constant``) or a cosine decay to 0 at ``total`` (``cosine``)."""
    if warmup > 0 and step < warmup:
        return (step + 1) / warmup
    if schedule == "cosine":
        t = (step - warmup) / max(total - warmup, 1)
        return 0.5 * (1.0 + math.cos(math.pi * min(max(t, 0.0), 1.0)))
    return 1.0


def set_learning_rates(p: Parts, cfg: TrainConfig, step: int, total: int) -> None:
    """Both optimisers' rates at ``step`` (stateless, so a resumed run continues the schedule)."""
    o = cfg.optim
    f = lr_factor(step, total, o.schedule, o.warmup_steps)
    for opt, base in ((p.opt_g, o.lr_generator), (p.opt_d, o.lr_discriminator)):
        for group in opt.param_groups:
            group["lr"] = base * f


def train_step(p: Parts, batch: dict[str, Any], cfg: TrainConfig, step: int = 0) -> dict[str, float]:
    """One generator step and (with L_adv on, every ``optim.disc_every`` steps) one
    discriminator step; returns the loss values and D's mean real / fake scores."""
    batch = {k: v.to(p.device, non_blocking=True) for k, v in batch.items()}
    pred = p.precision.forward(p.model, batch["image"])  # autocast when optim.amp is on; float32 out
    terms = generator_losses(pred, batch, p.body, p.renderer, p.disc, cfg.loss)
    p.opt_g.zero_grad(set_to_none=True)
    p.precision.step(terms["total"], p.opt_g)
    out = {k: float(v.detach()) for k, v in terms.items()}
    if cfg.loss.enabled("adv") and step % max(cfg.optim.disc_every, 1) == 0:
        out.update(discriminator_step(p, batch, pred, cfg.optim.disc_r1))
    return out


def discriminator_step(p: Parts, batch: dict[str, Any], pred: dict[str, Any], r1: float) -> dict[str, float]:
    """LSGAN discriminator update with an R1 penalty ``r1 / 2 * E ||grad_x D(x_real)||^2``
    (Mescheder et al. 2018): it keeps D smooth around the real poses, so D cannot saturate
    (score 1 on every real, 0 on every fake) and its gradient stays useful to the generator."""
    rot = batch["rotmat"].detach().requires_grad_(r1 > 0)
    beta = batch["beta"].detach().requires_grad_(r1 > 0)
    real = p.disc(rot, beta)
    fake = p.disc(pred["rotmat"].detach(), pred["beta"].detach())
    d_loss = lsgan_discriminator(real, fake)
    total = d_loss
    if r1 > 0:
        grads = torch.autograd.grad(sum(r.sum() for r in real), (rot, beta), create_graph=True)
        penalty = sum(g.pow(2).reshape(g.shape[0], -1).sum(1).mean() for g in grads)
        total = d_loss + 0.5 * r1 * penalty
    p.opt_d.zero_grad(set_to_none=True)
    total.backward()
    p.opt_d.step()
    return {"disc": float(d_loss.detach()), "d_real": float(sum(r.detach().mean() for r in real) / len(real)),
            "d_fake": float(sum(f.detach().mean() for f in fake) / len(fake))}  # fmt: skip


def _atomic_save(state: dict[str, Any], path: Path) -> None:
    """torch.save to a temporary file in the same directory, fsync, rename over ``path``, fsync the directory."""
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        torch.save(state, fh)


def save_checkpoint(path: Path, p: Parts, cfg: TrainConfig, step: int, epoch: int, template_hash: str,
                    optimisers: bool = True) -> None:  # fmt: skip
    """Model, discriminators, step, epoch, resolved config (and the optimisers unless ``optimisers=False``)."""
    state = {
        "model": p.model.state_dict(), "disc": p.disc.state_dict(), "step": step, "epoch": epoch,
        "config_json": json.dumps(cfg.to_dict()), "template_hash": template_hash,
    }  # fmt: skip
    if optimisers:
        state.update(opt_g=p.opt_g.state_dict(), opt_d=p.opt_d.state_dict())
    _atomic_save(state, path)


def save_step_checkpoint(run_dir: Path, p: Parts, cfg: TrainConfig, step: int, epoch: int, template_hash: str) -> Path:
    """``ckpt-STEP.pt`` (no optimiser state), then prune to ``output.keep``."""
    path = run_dir / step_checkpoint_name(step)
    save_checkpoint(path, p, cfg, step, epoch, template_hash, optimisers=False)
    prune_step_checkpoints(run_dir, cfg.output.keep)
    return path


def load_checkpoint(path: str | os.PathLike[str], device: Any = "cpu") -> dict[str, Any]:
    """Tensors and plain values only (``weights_only``): no code runs from the file. The
    structure is checked (``check_checkpoint``) before any caller reads it. A FIFO, device or
    socket at ``path`` is refused before it is opened (a read of it would wait for a writer)."""
    if os.path.exists(path) and not os.path.isfile(path):
        raise InputFileError(path, None, "a checkpoint written by 'mocagen train'", not_a_file(path))
    try:
        state = torch.load(path, map_location=device, weights_only=True)
    except Exception as exc:  # noqa: BLE001 - pickle/zip/runtime errors of a damaged or foreign file
        raise InputFileError(path, None, "a checkpoint written by 'mocagen train' (tensors only)",
                             f"an unreadable file ({type(exc).__name__})") from exc  # fmt: skip
    return check_checkpoint(state, path)


CHECKPOINT_KEYS = ("model", "config_json")  # what every reader of a checkpoint needs


def check_checkpoint(state: Any, path: str | os.PathLike[str]) -> dict[str, Any]:
    """``state`` as ``save_checkpoint`` writes it, else InputFileError naming ``path`` and the key:
    a mapping with CHECKPOINT_KEYS, ``config_json`` a JSON object, ``model`` (and ``disc``)
    state dicts of finite tensors, ``step`` and ``epoch`` ints when present."""
    if not isinstance(state, dict):
        raise InputFileError(path, None, "a checkpoint mapping written by 'mocagen train'", type(state).__name__)
    missing = [k for k in CHECKPOINT_KEYS if k not in state]
    if missing:
        raise InputFileError(path, None, f"a checkpoint with keys {', '.join(CHECKPOINT_KEYS)}",
                             f"no '{missing[0]}' (keys: {', '.join(sorted(map(str, state)))[:120]})")  # fmt: skip
    text = state["config_json"]
    if not isinstance(text, str):
        raise InputFileError(path, "config_json", "the run's config as JSON text", type(text).__name__)
    try:
        config = json_loads(text)
    except json.JSONDecodeError as exc:
        raise InputFileError(path, "config_json", "the run's config as JSON", f"text that is not JSON ({exc})") from None
    if not isinstance(config, dict):
        raise InputFileError(path, "config_json", "the run's config as a JSON object", type(config).__name__)
    for key in ("step", "epoch"):
        if key in state and (isinstance(state[key], bool) or not isinstance(state[key], int)):
            raise InputFileError(path, key, "an int", repr(state[key])[:40])
    for key in ("model", "disc"):
        if key in state:
            _check_state_dict(state[key], path, key)
    return dict(state)


def _check_state_dict(sd: Any, path: str | os.PathLike[str], key: str) -> None:
    if not isinstance(sd, dict) or not all(isinstance(v, torch.Tensor) for v in sd.values()):
        found = type(sd).__name__ if not isinstance(sd, dict) else "a mapping holding other values than tensors"
        raise InputFileError(path, key, "a state dict (parameter name -> tensor)", found)
    for name, t in sd.items():
        if t.is_floating_point() and not bool(torch.isfinite(t).all()):
            bad = int((~torch.isfinite(t)).sum())
            raise InputFileError(path, f"{key}.{name}", "finite weights", f"{bad} of {t.numel()} values NaN or infinite")


def load_weights(module: Any, state: dict[str, Any], key: str, path: str | os.PathLike[str]) -> None:
    """``module.load_state_dict(state[key])``, an InputFileError naming ``path`` and ``key`` when the
    checkpoint's tensors do not fit the model its own config describes (names, shapes)."""
    want, got = module.state_dict(), state[key]
    missing, extra = [k for k in want if k not in got], [k for k in got if k not in want]
    shaped = [k for k in want if k in got and tuple(got[k].shape) != tuple(want[k].shape)]
    if missing or extra or shaped:
        first = (f"'{shaped[0]}' of shape {list(got[shaped[0]].shape)} for {list(want[shaped[0]].shape)}" if shaped
                 else f"'{(missing or extra)[0]}' {'missing' if missing else 'unexpected'}")  # fmt: skip
        raise InputFileError(path, key, "the weights of the model its config_json describes",
                             f"tensors: {len(shaped)} of another shape, {len(missing)} missing, {len(extra)} unexpected "
                             f"(first: {first})")  # fmt: skip
    try:
        module.load_state_dict(got)
    except (RuntimeError, ValueError) as exc:  # dtypes torch cannot copy
        raise InputFileError(path, key, "the weights of the model its config_json describes", first_line(exc)[:200]) from None


class _Logger:
    """``losses.csv``; resumed at step N, the rows after N (logged by a run killed before its
    next checkpoint) are dropped first, so every step has one row."""

    def __init__(self, run_dir: Path, columns: list[str], resume: bool, resume_step: int = 0) -> None:
        self.path = run_dir / "losses.csv"
        self.columns = ["step", "epoch", *columns, "seconds"]
        new = not (resume and self.path.exists())
        if not new:
            self._cut_after(resume_step)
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

    def _cut_after(self, step: int) -> None:
        lines = self.path.read_text().splitlines(keepends=True)
        kept = lines[:1] + [ln for ln in lines[1:] if _row_step(ln) <= step]
        if len(kept) != len(lines):
            write_atomic(self.path, "".join(kept))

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


def _row_step(line: str) -> int:
    """A losses.csv row's step; a row that is not one (cut by a kill mid-write) sorts after every step."""
    head = line.split(",", 1)[0].strip()
    return int(head) if head.isdigit() and line.endswith("\n") else 1 << 62


def make_loader(cfg: TrainConfig, template: Template, split_name: str, augment: AugmentConfig | None,
                shuffle: bool, corrupt: CorruptionParams | None = None, corrupt_seed: int = 0) -> tuple[Any, ShardDataset]:  # fmt: skip
    """DataLoader and dataset of one split; ``corrupt``: every frame corrupted (ShardDataset)."""
    split = open_dataset(cfg.data.dataset)[split_name]
    ds = ShardDataset(split, template, cfg.data.input_res, cfg.data.render_res, cfg.data.correspondences,
                      augment, seed=cfg.optim.seed, corrupt=corrupt, corrupt_seed=corrupt_seed)  # fmt: skip
    gen = torch.Generator().manual_seed(cfg.optim.seed)
    loader = torch.utils.data.DataLoader(ds, batch_size=min(cfg.data.batch_size, len(ds)), shuffle=shuffle,
                                         drop_last=shuffle, num_workers=cfg.data.workers, generator=gen,
                                         persistent_workers=False,
                                         pin_memory=resolve_flag(cfg.data.pin_memory, pick_device(cfg.device)))  # fmt: skip
    return loader, ds


def train(cfg: TrainConfig, resume: bool = False, progress: Callable[[int, dict[str, float]], None] | None = None) -> Path:
    """Train per ``cfg``; returns the checkpoint path. ``progress(step, losses)`` is called every step."""
    if cfg.output.keep is not None and cfg.output.keep < 0:
        raise RecipeError(f"output.keep: expected a count >= 0 (or null for all), found {cfg.output.keep}")
    run_dir = Path(cfg.output.dir)
    ckpt = run_dir / CKPT_NAME
    special = special_files(run_dir) if run_dir.is_dir() else []
    if special:  # a write or a read of it would wait for another process
        raise RecipeError(f"{special[0]}: output.dir: expected a file (train writes it), found {not_a_file(special[0])}; "
                          "move it away, or train into a new output.dir")  # fmt: skip
    if not resume and (ckpt.exists() or (run_dir / "losses.csv").exists()):
        raise RecipeError(f"{run_dir}: output.dir holds a run already ({CKPT_NAME if ckpt.exists() else 'losses.csv'}); "
                          "--resume to continue it, or train into a new output.dir (or delete this one)")  # fmt: skip
    pick_device(cfg.device)
    split = open_dataset(cfg.data.dataset)[cfg.data.split]
    template = load_run_template(cfg, split)
    loader, ds = make_loader(cfg, template, cfg.data.split, cfg.augment, shuffle=True)
    p = build_parts(cfg, template, split.image_size[1])
    step = epoch = 0
    if resume and ckpt.exists():
        state = load_checkpoint(ckpt, p.device)
        changed = config_change(json.loads(state["config_json"]), json.loads(json.dumps(cfg.to_dict())))
        if changed is not None:
            raise RecipeError(f"{ckpt}: --resume with a config that changes what the run learns ({changed}); resume "
                              f"with the config it was trained with (only {', '.join(RESUME_MAY_CHANGE)} may change), "
                              "or train into a new output.dir")  # fmt: skip
        for key, obj in (("model", p.model), ("disc", p.disc), ("opt_g", p.opt_g), ("opt_d", p.opt_d)):
            try:
                obj.load_state_dict(state[key])
            except (RuntimeError, ValueError, KeyError) as e:  # another model config or trainer version
                raise RecipeError(f"{ckpt}: its {key} state does not fit this config ({first_line(e)[:160]}); "
                                  "resume with the config it was trained with, or train into a new output.dir") from None  # fmt: skip
        step, epoch = int(state["step"]), int(state["epoch"])
        log.info("resumed %s at step %d", ckpt, step)
    elif (weights := load_pretrained(p.model.backbone, cfg.model.backbone, cfg.model.pretrained)) is not None:
        log.info("backbone initialised from %s", weights)
    run_dir.mkdir(parents=True, exist_ok=True)
    write_atomic(run_dir / "config.json", json.dumps(cfg.to_dict(), indent=1))
    total_steps = cfg.optim.steps if cfg.optim.steps is not None else cfg.optim.epochs * len(loader)
    columns = [t for t in TERMS if cfg.loss.enabled(t)] + ["total"] + (["disc", "d_real", "d_fake"] if cfg.loss.enabled("adv") else [])
    logger = _Logger(run_dir, columns, resume, step)
    t0 = time.perf_counter()
    if step == 0 and not (run_dir / step_checkpoint_name(0)).exists():
        save_step_checkpoint(run_dir, p, cfg, 0, epoch, template.content_hash)
    p.model.train()
    try:
        while step < total_steps:
            ds.epoch = epoch
            for batch in worker_errors(loader):
                if step >= total_steps:
                    break
                set_learning_rates(p, cfg, step, total_steps)
                losses = train_step(p, batch, cfg, step)
                step += 1
                if progress is not None:
                    progress(step, losses)
                if step % cfg.output.log_every == 0 or step == total_steps:
                    logger.write({"step": step, "epoch": epoch, **losses, "seconds": round(time.perf_counter() - t0, 3)})
                if step % cfg.output.checkpoint_every == 0:
                    save_checkpoint(ckpt, p, cfg, step, epoch, template.content_hash)
                    save_step_checkpoint(run_dir, p, cfg, step, epoch, template.content_hash)
            epoch += 1
    finally:
        logger.close()
    save_checkpoint(ckpt, p, cfg, step, epoch, template.content_hash)
    if not (run_dir / step_checkpoint_name(step)).exists():
        save_step_checkpoint(run_dir, p, cfg, step, epoch, template.content_hash)
    return ckpt
