"""Training config values: every number finite and within its bound, one line naming the
file and the key, before a run directory exists."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import typing

import pytest

from mocagen.errors import RecipeError
from mocagen.train.config import TRAIN_LIMITS, TrainConfig, load_config

# keys with a check of their own (AugmentConfig.check)
OWN_CHECKS = {"augment.densepose", "augment.recrop"}


def test_every_number_key_has_a_bound():
    numeric = set()
    for section, cls in typing.get_type_hints(TrainConfig).items():
        if not dataclasses.is_dataclass(cls):
            continue
        for name, tp in typing.get_type_hints(cls).items():
            if not dataclasses.is_dataclass(tp) and (set(typing.get_args(tp)) or {tp}) & {int, float}:
                numeric.add(f"{section}.{name}")
    assert numeric - OWN_CHECKS == set(TRAIN_LIMITS), numeric ^ set(TRAIN_LIMITS)


@pytest.mark.parametrize(("key", "value", "expected"), [
    ("data.batch_size", 0, "an int in 1..65536, found 0"),
    ("data.workers", -1, "an int in 0..1024, found -1"),
    ("data.input_res", -3, "an int in 16..4096, found -3"),
    ("optim.steps", -1, "an int >= 0, found -1"),
    ("optim.epochs", -2, "an int >= 0, found -2"),
    ("optim.lr_generator", float("nan"), "a finite number >= 0, found nan"),
    ("optim.lr_discriminator", float("inf"), "a finite number >= 0, found inf"),
    ("loss.msk", -0.5, "a finite number >= 0, found -0.5"),
    ("model.dropout", 1.0, "a finite number in [0, 1), found 1.0"),
    ("render.sigma", 0.0, "a finite number > 0, found 0.0"),
    ("output.checkpoint_every", 0, "an int >= 1, found 0"),
])  # fmt: skip
def test_out_of_bound_values_name_file_and_key(tmp_path, key, value, expected):
    section, name = key.split(".")
    text = ".nan" if value != value else ".inf" if value == float("inf") else repr(value)  # YAML's spelling
    p = tmp_path / "c.yaml"
    p.write_text(f"{section}:\n  {name}: {text}\n")
    with pytest.raises(RecipeError) as info:
        load_config(p)
    assert str(info.value) == f"{p}: {key}: expected {expected}"
    with pytest.raises(RecipeError, match=rf"^<defaults>: {key}: expected "):
        load_config(None, {key: value})


def test_defaults_and_edges_load():
    cfg = load_config(None, {"optim.steps": 0, "data.workers": 0, "loss.adv": 0, "output.keep": 0, "model.dropout": 0.0})
    assert cfg.optim.steps == 0 and cfg.output.keep == 0
    assert load_config(None).data.batch_size == 128


def test_second_pose_reader_needs_part_stats(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("model:\n  pose_reader: mean\n")
    with pytest.raises(RecipeError) as info:
        load_config(p)
    assert str(info.value) == (f"{p}: model.pose_reader: mean expects model.part_stats: true beside it (that "
                               "reader reads the part statistics), found part_stats: false")  # fmt: skip
    assert load_config(p, {"model.part_stats": True}).model.pose_reader == "mean"
    with pytest.raises(RecipeError) as info:
        load_config(None, {"model.pose_reader": "cnn"})
    assert str(info.value) == "<defaults>: model.pose_reader: expected 'regressor' or 'stats' or 'mean', found 'cnn'"


def test_quadratic_stats_fit_needs_part_stats():
    with pytest.raises(RecipeError) as info:
        load_config(None, {"model.stats_fit": "quadratic"})
    assert str(info.value) == ("<defaults>: model.stats_fit: quadratic expects model.part_stats: true beside it "
                               "(the statistics it fits), found part_stats: false")  # fmt: skip
    with pytest.raises(RecipeError) as info:
        load_config(None, {"model.part_stats": True, "model.stats_fit": "cubic"})
    assert str(info.value) == "<defaults>: model.stats_fit: expected 'affine' or 'quadratic', found 'cubic'"
    assert load_config(None, {"model.part_stats": True, "model.stats_fit": "quadratic"}).model.stats_fit == "quadratic"
    assert load_config(None).model.stats_fit == "affine"


def test_several_stats_readers_need_the_second_reader():
    with pytest.raises(RecipeError) as info:
        load_config(None, {"model.part_stats": True, "model.stats_readers": 4})
    assert str(info.value) == ("<defaults>: model.stats_readers: 4 expects model.pose_reader: stats or mean "
                               "beside it (the part-statistics reader it sizes), found pose_reader: regressor")  # fmt: skip
    with pytest.raises(RecipeError) as info:
        load_config(None, {"model.part_stats": True, "model.pose_reader": "stats", "model.stats_readers": 0})
    assert str(info.value).startswith("<defaults>: model.stats_readers: expected an int")
    cfg = load_config(None, {"model.part_stats": True, "model.pose_reader": "stats", "model.stats_readers": 8})
    assert cfg.model.stats_readers == 8
    assert load_config(None).model.stats_readers == 1


def test_train_cli_refuses_before_the_run_directory_exists(tmp_path):
    out = tmp_path / "run"
    p = tmp_path / "c.yaml"
    p.write_text(f"output:\n  dir: {out}\ndata:\n  batch_size: 0\n")
    proc = subprocess.run([sys.executable, "-m", "mocagen", "train", str(p)], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr == f"error: {p}: data.batch_size: expected an int in 1..65536, found 0\n"
    assert not out.exists()
    proc = subprocess.run([sys.executable, "-m", "mocagen", "train", str(p), "--set", "data.batch_size=4",
                           "--set", "optim.lr_generator=.nan"], capture_output=True, text=True)  # fmt: skip
    assert proc.returncode == 2
    assert proc.stderr == f"error: {p}: optim.lr_generator: expected a finite number >= 0, found nan\n"
    assert not out.exists()
