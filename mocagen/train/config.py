"""Training configuration: YAML (``yaml.safe_load``) mapped onto dataclasses.

Unknown keys and wrong types raise RecipeError naming the file, the key, expected vs
found, and a near miss when there is one. Every key is documented in the README
("Reading shards and training").
"""

from __future__ import annotations

import dataclasses
import difflib
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from mocagen.errors import RecipeError
from mocagen.train.data import AugmentConfig
from mocagen.train.losses import LossWeights


@dataclass
class DataConfig:
    """dataset: build output directory; split: split trained on; eval_split: split evaluated;
    template: template .npz (None = the cached default); batch_size; workers: DataLoader
    processes; input_res: network input side; render_res: soft-renderer / mask side;
    correspondences: dense correspondences per sample."""

    dataset: str = "out/smoke"
    split: str = "train"
    eval_split: str = "test"
    template: str | None = None
    batch_size: int = 128
    workers: int = 0
    input_res: int = 224
    render_res: int = 56
    correspondences: int = 256


@dataclass
class ModelConfig:
    """backbone: resnet50 | resnet18 | tiny; iterations: regressor updates; hidden: FC width."""

    backbone: str = "resnet50"
    iterations: int = 3
    hidden: int = 1024


@dataclass
class RenderConfig:
    """samples: surface samples splatted; sigma: Gaussian radius (render px); radius: footprint
    half-size (px); gamma: soft z-buffer depth scale (m)."""

    samples: int = 8192
    sigma: float = 0.6
    radius: int = 2
    gamma: float = 0.02


@dataclass
class OptimConfig:
    """Adam; lr_generator, lr_discriminator; epochs, or steps when set (takes precedence);
    seed of initialisation, shuffling and augmentation."""

    lr_generator: float = 1e-5
    lr_discriminator: float = 1e-4
    epochs: int = 30
    steps: int | None = None
    seed: int = 0


@dataclass
class OutputConfig:
    """dir: run directory (checkpoints, losses.csv, config.json); checkpoint_every, log_every: steps."""

    dir: str = "runs/densarac"
    checkpoint_every: int = 500
    log_every: int = 10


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


def _check_type(value: Any, hint: Any, where: str, source: str) -> Any:
    hint_s = str(hint)
    allowed: list[type] = []
    for name, typ in (("bool", bool), ("int", int), ("float", float), ("str", str)):
        if name in hint_s.replace("Optional", ""):
            allowed.append(typ)
    if value is None and "None" in hint_s:
        return None
    if float in allowed and isinstance(value, int) and not isinstance(value, bool):
        return float(value) if int not in allowed else value
    if isinstance(value, bool) and bool not in allowed:
        allowed = []
    if not any(isinstance(value, t) for t in allowed):
        raise RecipeError(f"{source}: {where}: expected {hint_s}, found {value!r}")
    return value


def _fill(cls: Any, raw: Any, prefix: str, source: str) -> Any:
    if not isinstance(raw, dict):
        raise RecipeError(f"{source}: {prefix or 'top level'}: expected a mapping, found {raw!r}")
    flds = {f.name: f for f in dataclasses.fields(cls)}
    kwargs: dict[str, Any] = {}
    for key, value in raw.items():
        where = f"{prefix}{key}"
        if key not in flds:
            near = difflib.get_close_matches(str(key), list(flds), n=1)
            hint = f"; did you mean '{prefix}{near[0]}'?" if near else f"; known keys: {sorted(flds)}"
            raise RecipeError(f"{source}: unknown key '{where}'{hint}")
        typ = flds[key].type
        sub = getattr(cls, "__dataclass_fields__", {})[key].default_factory  # type: ignore[misc]
        if dataclasses.is_dataclass(sub):
            kwargs[key] = _fill(sub, value, f"{where}.", source)
        else:
            kwargs[key] = _check_type(value, typ, where, source)
    return cls(**kwargs)


def load_config(path: str | os.PathLike[str] | None = None, overrides: dict[str, Any] | None = None) -> TrainConfig:
    """Read a YAML training config (None: all defaults) and apply ``section.key`` overrides."""
    raw: dict[str, Any] = {}
    source = str(path) if path is not None else "<defaults>"
    if path is not None:
        try:
            raw = yaml.safe_load(Path(path).read_text()) or {}
        except OSError as exc:
            raise RecipeError(f"{source}: cannot read ({exc})") from exc
        except yaml.YAMLError as exc:
            raise RecipeError(f"{source}: not valid YAML ({exc})") from exc
    for dotted, value in (overrides or {}).items():
        node = raw
        *heads, last = dotted.split(".")
        for h in heads:
            node = node.setdefault(h, {})
        node[last] = value
    return _fill(TrainConfig, raw, "", source)
