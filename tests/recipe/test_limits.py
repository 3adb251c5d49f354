"""Every value a worker would reject is refused where the recipe is loaded, in one line
``FILE: KEY: expected ..., found ...``; bounded YAML (alias bombs, nesting, encoding)."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import time
import typing
from pathlib import Path

import pytest

from mocagen.errors import RecipeError
from mocagen.recipe import load_recipe, recipe_from_dict
from mocagen.recipe.schema import LIMITS, IdentitySource, Recipe

BASE = {"sources": {"motions": "data/*.bvh", "identities": {"random": 16}}}
REPO = Path(__file__).resolve().parents[2]


def _has_number(tp: typing.Any) -> bool:
    return tp in (int, float) or any(_has_number(a) for a in typing.get_args(tp) if a is not Ellipsis)


def _numeric_keys(tp: type, prefix: str = "") -> list[str]:
    """Dotted keys of every int / number field (scalars, optionals, tuples) of a recipe."""
    out = []
    hints = typing.get_type_hints(tp)
    for f in dataclasses.fields(tp):
        sub, key = hints[f.name], f"{prefix}{f.name}"
        if dataclasses.is_dataclass(sub):
            out += _numeric_keys(sub, key + ".")
        elif _has_number(sub):
            out.append(key)
    return out


def test_every_number_key_is_bounded() -> None:
    keys = _numeric_keys(Recipe)
    assert "sampling.camera.fov_deg" in keys and "sources.identities.random" in keys and "seed" in keys
    assert len(keys) == 26
    assert sorted(keys) == sorted(LIMITS)
    assert IdentitySource.__dataclass_fields__["random"].default is None


def _msg(patch: dict, sets: tuple[str, ...] = ()) -> str:
    raw = {**BASE, **patch}
    with pytest.raises(RecipeError) as err:
        recipe_from_dict(raw, "r.yaml", list(sets))
    return str(err.value)


@pytest.mark.parametrize(
    ("patch", "expected"),
    [
        ({"sampling": {"camera": {"fov_deg": [30, 200]}}},
         "sampling.camera.fov_deg: expected [lo, hi] with lo <= hi, each in (0, 180), found [30.0, 200.0]"),
        ({"sampling": {"camera": {"fov_deg": [60, 40]}}},
         "sampling.camera.fov_deg: expected [lo, hi] with lo <= hi, each in (0, 180), found [60.0, 40.0]"),
        ({"sampling": {"camera": {"azimuth_deg": [float("nan"), 10]}}},
         "sampling.camera.azimuth_deg: expected [lo, hi] with lo <= hi, each in [-360, 360], found [nan, 10.0]"),
        ({"sampling": {"camera": {"distance_m": float("inf")}}},
         "sampling.camera.distance_m: expected [lo, hi] with lo <= hi, each in (0.05, 1000], found [inf, inf]"),
        ({"sampling": {"camera": {"distance_m": [0.05, 4]}}},
         "sampling.camera.distance_m: expected [lo, hi] with lo <= hi, each in (0.05, 1000], found [0.05, 4.0]"),
        ({"sampling": {"camera": {"elevation_deg": [-100, 0]}}},
         "sampling.camera.elevation_deg: expected [lo, hi] with lo <= hi, each in [-90, 90], found [-100.0, 0.0]"),
        ({"sampling": {"camera": {"roll_deg": float("-inf")}}},
         "sampling.camera.roll_deg: expected [lo, hi] with lo <= hi, each in [-360, 360], found [-inf, -inf]"),
        ({"sampling": {"camera": {"person_px": -5}}},
         "sampling.camera.person_px: expected [lo, hi] with lo <= hi, each in (0, 16384], found [-5.0, -5.0]"),
        ({"sampling": {"camera": {"person_px": [100, 300]}}},
         "sampling.camera.person_px: expected [lo, hi] within the 224 px crop (render.resolution), found [100.0, 300.0]"),
        ({"sampling": {"camera": {"image_size": [0, 0]}}},
         "sampling.camera.image_size: expected [an int, an int] in 1..16384, found [0, 0]"),
        ({"render": {"resolution": [0, 0]}}, "render.resolution: expected [an int, an int] in 16..4096, found [0, 0]"),
        ({"render": {"resolution": [64, 48]}}, "render.resolution: expected a square [S, S] (the crop is square), found [64, 48]"),
        ({"render": {"channels": ["iuv", "depth", "iuv"]}}, "render.channels: expected each channel once, found ['iuv', 'depth', 'iuv']"),
        ({"output": {"compression": {"level": 1000}}},
         "output.compression.level: expected an int in 1..22 for codec 'zstd', found 1000"),
        ({"output": {"compression": {"codec": "gzip", "level": 12}}},
         "output.compression.level: expected an int in 0..9 for codec 'gzip', found 12"),
        ({"output": {"compression": {"codec": "lzf", "level": -1}}},
         "output.compression.level: expected an int in 0..22, found -1"),
        ({"output": {"compression": {"chunk_frames": 10**9}}},
         "output.compression.chunk_frames: expected an int in 1..1024, found 1000000000"),
        ({"output": {"compression": {"chunk_frames": 1e9}}},
         "output.compression.chunk_frames: expected an int, found 1000000000.0"),
        ({"output": {"compression": {"gt_chunk_frames": 0}}},
         "output.compression.gt_chunk_frames: expected an int in 1..65536, found 0"),
        ({"render": {"resolution": [4096, 4096], "channels": ["iuv", "face_id"]}, "output": {"compression": {"chunk_frames": 64}}},
         "output.compression.chunk_frames: expected an int in 1..42 (HDF5 chunks under 4 GiB: barycentric is "
         "100663296 bytes a frame at 4096x4096), found 64"),
        ({"output": {"shard_size_mb": 0}}, "output.shard_size_mb: expected a number in (0, 1e+06], found 0.0"),
        ({"output": {"shard_size_mb": float("nan")}}, "output.shard_size_mb: expected a number in (0, 1e+06], found nan"),
        ({"output": {"shard_size_mb": 10**400}},
         "output.shard_size_mb: expected a number, found 1" + "0" * 76 + "..." + ". it is too large"),
        ({"split": {"train_fraction": float("nan")}}, "split.train_fraction: expected a number in (0, 1), found nan"),
        ({"split": {"train_sequences": 0}}, "split.train_sequences: expected an int >= 1, found 0"),
        ({"sampling": {"shapes_per_sequence": 5000}}, "sampling.shapes_per_sequence: expected an int in 1..1000, found 5000"),
        ({"sampling": {"shapes_per_sequence": 17}},
         "sampling.shapes_per_sequence: expected at most the 16 identities of sources.identities, found 17"),
        ({"sampling": {"max_frames": 10**7}}, "sampling.max_frames: expected an int in 1..18000, found 10000000"),
        ({"sampling": {"frame_stride": -2}}, "sampling.frame_stride: expected an int in 1..18000, found -2"),
        ({"seed": -1}, "seed: expected an int in 0..9223372036854775807, found -1"),
        ({"seed": 2**64}, "seed: expected an int in 0..9223372036854775807, found 18446744073709551616"),
        ({"parallel": {"workers": 100000}}, "parallel.workers: expected an int in 0..4096, found 100000"),
        ({"parallel": {"scheduler": " "}}, "parallel.scheduler: expected null or an address like tcp://HOST:PORT, found ' '"),
        ({"sources": {"motions": "x", "identities": {"random": 100_000_000}}},
         "sources.identities.random: expected an int in 1..100000, found 100000000"),
        ({"sources": {"motions": "x", "identities": {"sample": 0}}},
         "sources.identities.sample: expected an int in 1..100000, found 0"),
        ({"sources": {"motions": "x", "identities": {"random": 16, "seed": -3}}},
         "sources.identities.seed: expected an int in 0..9223372036854775807, found -3"),
        ({"sources": {"motions": ["a/*.bvh", ""], "identities": {"random": 16}}},
         "sources.motions[1]: expected a glob or file path, found ''"),
        ({"sources": {"motions": "x", "identities": {"random": 16}, "template": ""}},
         "sources.template: expected null or a file path, found ''"),
        ({"sources": {"motions": "x", "identities": {"random": 16}, "joint_map": "mixamoo"}},
         "sources.joint_map: expected 'auto', a built-in map (mixamo, cmu_mb, cmu_max, cmu_daz, bandai, generic_bvh, "
         "generic_uparm, makehuman) or a .yaml joint map file, found 'mixamoo'"),
        ({"output": {"dir": ""}}, "output.dir: expected a dataset directory, found ''"),
        ({"output": {"dir": "/"}}, "output.dir: expected a dataset directory, not the filesystem root, found '/'"),
        ({"output": {"dir": "/tmp/.."}}, "output.dir: expected a dataset directory, not the filesystem root, found '/tmp/..'"),
    ],
)
def test_bad_values_are_one_line(patch: dict, expected: str) -> None:
    assert _msg(patch) == "r.yaml: " + expected


def test_home_dir_refused_and_tilde_expanded(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("HOME", str(tmp_path))
    assert _msg({}, ("output.dir='~'",)) == (
        f"r.yaml: output.dir: expected a dataset directory, not the home directory itself ({tmp_path}), found '~'")
    assert _msg({"output": {"dir": str(tmp_path) + "/"}}).endswith(f"found '{tmp_path}/'")
    r = recipe_from_dict(BASE, "r.yaml", ["output.dir=~/data/out"])
    assert r.output.dir == f"{tmp_path}/data/out"
    assert recipe_from_dict(BASE, "r.yaml").output.dir == "out/dataset"  # relative stays relative


def test_good_edge_values_pass() -> None:
    r = recipe_from_dict({**BASE, "sampling": {"camera": {"fov_deg": [0.5, 179.5], "person_px": [224, 224],
                                                          "distance_m": 0.2, "image_size": [16384, 1]}},
                          "output": {"compression": {"codec": "gzip", "level": 0, "chunk_frames": 1024}}}, "r.yaml")
    assert r.sampling.camera.fov_deg == (0.5, 179.5) and r.sampling.camera.person_px == (224.0, 224.0)
    assert r.output.compression.level == 0


def _write(tmp_path: Path, data: bytes, name: str = "r.yaml") -> Path:
    p = tmp_path / name
    p.write_bytes(data)
    return p


BOMB = "".join(f"{b}: &{b} [{', '.join([f'*{a}'] * 9)}]\n" for a, b in zip("abcdefgh", "bcdefghi", strict=True))
BOMB = 'a: &a ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]\n' + BOMB


def test_alias_bomb_is_refused_fast(tmp_path: Path) -> None:
    p = _write(tmp_path, BOMB.encode())
    assert len(BOMB) < 700 and BOMB.count("*") == 72
    t0 = time.perf_counter()
    with pytest.raises(RecipeError) as err:
        load_recipe(p)
    assert time.perf_counter() - t0 < 0.2
    assert str(err.value) == (f"{p}: expected YAML of at most 1048576 values and characters once aliases (*name) "
                              "are expanded, found more than 1048576 (an alias bomb?)")
    # a few aliases (shared ranges) are fine
    ok = _write(tmp_path, b"sources: {motions: x, identities: {random: 16}}\n"
                          b"sampling: {camera: {azimuth_deg: &r [-20, 20], roll_deg: *r}}\n", "ok.yaml")
    assert load_recipe(ok).sampling.camera.roll_deg == (-20.0, 20.0)


def test_recursive_alias_and_deep_nesting(tmp_path: Path) -> None:
    with pytest.raises(RecipeError) as err:
        load_recipe(_write(tmp_path, b"a: &a [*a]\n"))
    assert str(err.value) == f"{tmp_path / 'r.yaml'}: expected a recipe without recursive aliases, found one that contains itself"
    with pytest.raises(RecipeError) as err:
        load_recipe(_write(tmp_path, b"a: " + b"[" * 40 + b"]" * 40 + b"\n"))
    assert str(err.value) == f"{tmp_path / 'r.yaml'}: expected at most 32 levels of nesting, found more"
    flow = "{" + ", ".join(BOMB.splitlines()) + "}"
    with pytest.raises(RecipeError) as err:
        recipe_from_dict(BASE, "r.yaml", [f"name={flow}"])
    assert str(err.value) == ("r.yaml: --set name: expected YAML of at most 1048576 values and characters once "
                              "aliases (*name) are expanded, found more than 1048576 (an alias bomb?)")
    with pytest.raises(RecipeError) as err:
        recipe_from_dict(BASE, "r.yaml", ["name=&a [x, *a]"])
    assert str(err.value) == "r.yaml: --set name: expected a recipe without recursive aliases, found one that contains itself"


def test_huge_int_and_non_utf8(tmp_path: Path) -> None:
    with pytest.raises(RecipeError) as err:
        load_recipe(_write(tmp_path, b"seed: " + b"9" * 5000 + b"\n"))
    assert str(err.value).startswith(f"{tmp_path / 'r.yaml'}: not valid YAML (Exceeds the limit (4300 digits)")
    with pytest.raises(RecipeError) as err:
        load_recipe(_write(tmp_path, b"name: ok\nsources: {motions: caf\xe9}\n"))
    assert str(err.value) == f"{tmp_path / 'r.yaml'}:2: expected UTF-8 text, found byte 0xe9 at offset 31"


def test_train_config_shares_the_reader(tmp_path: Path) -> None:
    from mocagen.train.config import load_config

    with pytest.raises(RecipeError) as err:
        load_config(_write(tmp_path, b"optim:\n  lr_generator: 1e-3 \xff\n", "c.yaml"))
    assert str(err.value) == f"{tmp_path / 'c.yaml'}:2: expected UTF-8 text, found byte 0xff at offset 28"
    with pytest.raises(RecipeError) as err:
        load_config(_write(tmp_path, BOMB.encode(), "c.yaml"))
    assert "an alias bomb?" in str(err.value)
    with pytest.raises(RecipeError) as err:
        load_config(tmp_path / "missing.yaml")
    assert str(err.value) == f"{tmp_path / 'missing.yaml'}: config file not found"


@pytest.mark.parametrize(
    ("data", "line"),
    [
        (b"name: caf\xe9\n", "r.yaml:1: expected UTF-8 text, found byte 0xe9 at offset 9"),
        (BOMB.encode(), "r.yaml: expected YAML of at most 1048576 values and characters once aliases (*name) "
                        "are expanded, found more than 1048576 (an alias bomb?)"),
        (b"sources: {motions: builtin:synth, identities: {random: 16}}\nsampling: {camera: {fov_deg: [30, 200]}}\n",
         "r.yaml: sampling.camera.fov_deg: expected [lo, hi] with lo <= hi, each in (0, 180), found [30.0, 200.0]"),
    ],
)
def test_cli_dry_run_one_line_exit_2(tmp_path: Path, data: bytes, line: str) -> None:
    _write(tmp_path, data)
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.run([sys.executable, "-m", "mocagen", "build", "r.yaml", "--dry-run"], cwd=tmp_path,
                          capture_output=True, text=True, env=env, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr == f"error: {line}\n" and proc.stdout == ""
    assert not (tmp_path / "out").exists()
