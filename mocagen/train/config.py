"""Training configuration: YAML (``yaml.safe_load``) mapped onto dataclasses.

Unknown keys and wrong types raise RecipeError naming the file, the key, expected vs
found, and a near miss when there is one. Every key is documented in docs/training.md
("Reading shards and training").
"""

from __future__ import annotations

import copy
import dataclasses
import os
from dataclasses import dataclass, field
from typing import Any, Literal

from mocagen.errors import RecipeError
from mocagen.recipe.load import dataclass_from_mapping, read_yaml_mapping
from mocagen.recipe.schema import Bound
from mocagen.train.data import AugmentConfig
from mocagen.train.losses import LossWeights


@dataclass
class DataConfig:
    """dataset: build output directory; split: split trained on; eval_split: split evaluated;
    template: template .npz (None = the cached default); batch_size; workers: DataLoader
    processes; input_res: network input side; render_res: soft-renderer / mask side;
    correspondences: dense correspondences per sample; pin_memory: page-locked batches for
    asynchronous host-to-GPU copies (auto: on when training on CUDA)."""

    dataset: str = "out/smoke"
    split: str = "train"
    eval_split: str = "test"
    template: str | None = None
    batch_size: int = 128
    workers: int = 0
    input_res: int = 224
    render_res: int = 56
    correspondences: int = 256
    pin_memory: Literal["auto"] | bool = "auto"


@dataclass
class ModelConfig:
    """backbone: resnet50 | resnet18 | small | tiny; iterations: regressor updates; hidden: FC
    width; encoding: iuv (3 channels) | onehot (25 part channels + U, V + x, y); dropout:
    regressor; pretrained: none | imagenet (torchvision's weights from the local torch hub
    cache, never downloaded) | PATH (a local backbone state dict with torchvision parameter
    names); channels_last: NHWC memory layout for the backbone (auto: on CUDA); part_stats:
    also feed the regressor each part's (U, V) -> image affine fit, area, centroid and spread
    (model.part_stats; what makes body shape learnable at 128 px, docs/training.md, "Why these settings");
    pose_reader: regressor | stats | mean: where evaluation's joint rotations (all but the root)
    come from: the regressor, a second reader trained on the part statistics alone, or the
    chordal mean of the two (stats and mean need part_stats; docs/training.md, "Model");
    stats_readers: how many MLPs that second reader is, each trained on its own from its own
    initial weights; it gives their chordal mean (more than 1 needs pose_reader stats or mean);
    stats_fit: affine | quadratic: the part statistics' fit of each part's (U, V) -> image map;
    quadratic adds its second-order terms, how the part's chart bends in the image (needs
    part_stats; docs/training.md, "Model");
    flip_test: ``evaluate`` and ``predict`` average each prediction with the mirrored prediction
    on the mirrored image (mocagen.train.fliptest); training is unchanged."""

    backbone: Literal["resnet50", "resnet18", "small", "tiny"] = "resnet50"
    iterations: int = 3
    hidden: int = 1024
    encoding: Literal["iuv", "onehot"] = "iuv"
    dropout: float = 0.5
    pretrained: str = "none"
    channels_last: Literal["auto"] | bool = "auto"
    part_stats: bool = False
    pose_reader: Literal["regressor", "stats", "mean"] = "regressor"
    stats_readers: int = 1
    stats_fit: Literal["affine", "quadratic"] = "affine"
    flip_test: bool = False


@dataclass
class RenderConfig:
    """samples: surface samples splatted; kernel: ``box`` (the render pixel's square, linear over
    ``ramp`` px at its border) or ``gaussian``; sigma: Gaussian radius (render px); radius: its
    footprint half-size (px); gamma: soft z-buffer depth scale (m)."""

    samples: int = 8192
    kernel: Literal["box", "gaussian"] = "box"
    ramp: float = 0.5
    sigma: float = 0.6
    radius: int = 2
    gamma: float = 0.02


@dataclass
class OptimConfig:
    """Adam; lr_generator, lr_discriminator; schedule: constant | cosine (both learning rates
    decay to 0 over the run after ``warmup_steps`` of linear warm-up); weight_decay (AdamW
    when > 0); disc_every: discriminator update every n generator steps; disc_r1: weight
    of the discriminator's R1 gradient penalty on real samples (0 = off); epochs, or steps
    when set (takes precedence); seed of initialisation, shuffling and augmentation; amp:
    mixed precision of the network's forward (auto: bf16 on CUDA where supported, else fp16
    with a gradient scaler; off on CPU)."""

    lr_generator: float = 1e-5
    lr_discriminator: float = 1e-4
    schedule: Literal["constant", "cosine"] = "constant"
    warmup_steps: int = 0
    weight_decay: float = 0.0
    disc_every: int = 1
    disc_r1: float = 0.0
    epochs: int = 30
    steps: int | None = None
    seed: int = 0
    amp: Literal["auto", "off", "bf16", "fp16"] = "auto"


@dataclass
class OutputConfig:
    """dir: run directory (checkpoints, losses.csv, config.json); checkpoint_every, log_every: steps;
    keep: newest ckpt-STEP.pt files kept besides step 0 (None: all)."""

    dir: str = "runs/densarac"
    checkpoint_every: int = 500
    log_every: int = 10
    keep: int | None = None


@dataclass
class TrainConfig:
    data: DataConfig = field(default_factory=DataConfig)
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    render: RenderConfig = field(default_factory=RenderConfig)
    loss: LossWeights = field(default_factory=LossWeights)
    optim: OptimConfig = field(default_factory=OptimConfig)
    output: OutputConfig = field(default_factory=OutputConfig)
    device: str = "auto"

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


SEED_MAX = 2**63 - 1

# Every int / number key of the config and its bound (ints: lo..hi; numbers: finite and within);
# tests/train/test_config.py checks that every such key is here. augment.densepose, .recrop and
# .densepose_params have their own checks (AugmentConfig.check).
TRAIN_LIMITS: dict[str, Bound] = {
    "data.batch_size": Bound(1, 65536),
    "data.workers": Bound(0, 1024),
    "data.input_res": Bound(16, 4096),
    "data.render_res": Bound(4, 4096),
    "data.correspondences": Bound(0, 65536),
    "augment.flip_prob": Bound(0.0, 1.0),
    "augment.scale": Bound(0.0, 1.0, open_hi=True),
    "augment.translate": Bound(0.0, 2.0),
    "augment.occlusion_prob": Bound(0.0, 1.0),
    "augment.occlusion_max": Bound(0.0, 1.0),
    "augment.rotate": Bound(0.0, 180.0),
    "model.iterations": Bound(1, 100),
    "model.hidden": Bound(1, 65536),
    "model.dropout": Bound(0.0, 1.0, open_hi=True),
    "model.stats_readers": Bound(1, 64),
    "render.samples": Bound(1, 1 << 24),
    "render.ramp": Bound(0.0),
    "render.sigma": Bound(0.0, open_lo=True),
    "render.radius": Bound(0, 64),
    "render.gamma": Bound(0.0, open_lo=True),
    **{f"loss.{f.name}": Bound(0.0) for f in dataclasses.fields(LossWeights)},
    "optim.lr_generator": Bound(0.0),
    "optim.lr_discriminator": Bound(0.0),
    "optim.warmup_steps": Bound(0),
    "optim.weight_decay": Bound(0.0),
    "optim.disc_every": Bound(1),
    "optim.disc_r1": Bound(0.0),
    "optim.epochs": Bound(0),
    "optim.steps": Bound(0),
    "optim.seed": Bound(0, SEED_MAX),
    "output.checkpoint_every": Bound(1),
    "output.log_every": Bound(1),
    "output.keep": Bound(0),
}


def _check_limits(cfg: TrainConfig, source: str) -> None:
    """RecipeError naming ``source`` and the key of the first value outside TRAIN_LIMITS."""
    for key, bound in TRAIN_LIMITS.items():
        section, name = key.split(".")
        value = getattr(getattr(cfg, section), name)
        if value is not None and not bound.holds(value):
            integer = isinstance(value, int)
            raise RecipeError(f"{source}: {key}: expected {'an int' if integer else 'a finite number'} "
                              f"{bound.describe(integer)}, found {value!r}")  # fmt: skip


def load_config(path: str | os.PathLike[str] | None = None, overrides: dict[str, Any] | None = None,
                source: str | None = None) -> TrainConfig:  # fmt: skip
    """Read a YAML training config (None: all defaults) and apply ``section.key`` overrides;
    ``source``: the file errors name (default: ``path``), e.g. the checkpoint a config came from.
    Every value is checked (types, TRAIN_LIMITS) before anything is written. When the file alone
    is valid, an override's fault reads ``SOURCE: --set KEY: ...``."""
    raw: dict[str, Any] = {}
    source = source or (str(path) if path is not None else "<defaults>")
    if path is not None:
        raw = read_yaml_mapping(path, "config")  # bounded, UTF-8, one-line errors (as recipes)
    given = copy.deepcopy(raw)
    for dotted, value in (overrides or {}).items():
        node = raw
        *heads, last = dotted.split(".")
        for h in heads:
            node = node.setdefault(h, {})
        node[last] = value
    try:
        return _checked_config(raw, source)
    except RecipeError as exc:
        if path is None or not overrides or not str(exc).startswith(f"{source}: "):
            raise
        try:
            _checked_config(given, source)
        except RecipeError:
            raise exc from None
        # the file alone is fine: the fault is in an override
        raise RecipeError(f"{source}: --set {str(exc)[len(source) + 2 :]}") from None


def _checked_config(raw: dict[str, Any], source: str) -> TrainConfig:
    """``raw`` as a TrainConfig, every value checked (types, augment, TRAIN_LIMITS)."""
    cfg: TrainConfig = dataclass_from_mapping(TrainConfig, raw, source)
    bad = cfg.augment.check()
    if bad is not None:
        raise RecipeError(f"{source}: {bad}")
    _check_limits(cfg, source)
    if cfg.model.pose_reader != "regressor" and not cfg.model.part_stats:
        raise RecipeError(f"{source}: model.pose_reader: {cfg.model.pose_reader} expects model.part_stats: true "
                          "beside it (that reader reads the part statistics), found part_stats: false")  # fmt: skip
    if cfg.model.stats_fit != "affine" and not cfg.model.part_stats:
        raise RecipeError(f"{source}: model.stats_fit: {cfg.model.stats_fit} expects model.part_stats: true beside it "
                          "(the statistics it fits), found part_stats: false")  # fmt: skip
    if cfg.model.stats_readers > 1 and cfg.model.pose_reader == "regressor":
        raise RecipeError(f"{source}: model.stats_readers: {cfg.model.stats_readers} expects model.pose_reader: stats "
                          "or mean beside it (the part-statistics reader it sizes), found pose_reader: regressor")  # fmt: skip
    return cfg
