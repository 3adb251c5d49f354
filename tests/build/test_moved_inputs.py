"""The same recipe gives the same split, plan and shard bytes wherever the cache, the
working directory and the motion folder live: sequence ids come from what the recipe
names (glob-relative paths, builtin:synth:SEED/NAME), never from absolute paths."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

RECIPE = """name: moved
seed: 11
sources:
  motions: ["{motions}/**/*.bvh", "builtin:synth:3:1"]
  identities: {{sample: 6, seed: 2}}
sampling:
  shapes_per_sequence: 1
  frame_stride: 4
  max_frames: 2
split:
  train_fraction: 0.7
  train_identities: 4
render:
  resolution: [64, 64]
  channels: [iuv, depth]
output:
  dir: {out}
parallel:
  workers: 1
"""

pytestmark = pytest.mark.gl


def _build(tmp: Path, tag: str, motions: Path) -> Path:
    work, out = tmp / f"cwd-{tag}", tmp / f"out-{tag}"
    work.mkdir()
    (work / "recipe.yaml").write_text(RECIPE.format(motions=motions, out=out))
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MOCAGEN_CACHE": str(tmp / f"cache-{tag}")}
    proc = subprocess.run([sys.executable, "-m", "mocagen", "build", "recipe.yaml", "--no-progress", "--backend", "serial"],
                          capture_output=True, text=True, env=env, cwd=work)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return out


def test_moved_cache_cwd_and_data_give_the_same_dataset(tmp_path: Path) -> None:
    from mocagen.errors import RenderError
    from mocagen.motion.synth import write_synth_clips
    from mocagen.render.platforms import get_context

    try:
        get_context()
    except RenderError as exc:
        pytest.skip(f"no off-screen GL: {exc}")
    first = tmp_path / "data-a" / "mocap"
    (first / "set1").mkdir(parents=True)
    write_synth_clips(first / "set1")
    second = tmp_path / "elsewhere" / "copy"
    shutil.copytree(first, second)
    a, b = _build(tmp_path, "a", first), _build(tmp_path, "b", second)
    split_a, split_b = ((o / "plan" / "split.json").read_text() for o in (a, b))
    assert split_a == split_b
    ids = [s["id"] for side in json.loads(split_a)["sequences"].values() for s in side]
    assert len(ids) == 8 + 3
    assert sorted(i for i in ids if i.startswith("builtin:synth:1/")) == [f"builtin:synth:1/synth-1-0000{k}.bvh" for k in range(3)]
    assert sum(i.startswith("set1/") for i in ids) == 8
    assert not any(str(tmp_path) in i or str(tmp_path).lstrip("/") in i for i in ids)
    man_a, man_b = (json.loads((o / "manifest.json").read_text()) for o in (a, b))
    assert man_a["plan_hash"] == man_b["plan_hash"]
    assert [(s["name"], s["sha256"]) for s in man_a["shards"]] == [(s["name"], s["sha256"]) for s in man_b["shards"]]
    assert len(man_a["shards"]) == 2


def test_clashing_names_get_their_sha256(tmp_path: Path) -> None:
    from mocagen.pipeline.inputs import resolve_motions
    from mocagen.recipe.load import load_recipe

    for sub in ("a", "b"):
        (tmp_path / sub).mkdir()
        (tmp_path / sub / "walk.bvh").write_text(f"HIERARCHY {sub}\n")
    text = RECIPE.replace('"{motions}/**/*.bvh", "builtin:synth:3:1"', f'"{tmp_path}/a/*.bvh", "{tmp_path}/b/*.bvh"')
    (tmp_path / "r.yaml").write_text(text.format(out=tmp_path / "out"))
    recipe = load_recipe(tmp_path / "r.yaml")
    ids = [m.id for m in resolve_motions(recipe, tmp_path / "out")]
    assert len(ids) == 2 and all(i.startswith("walk.bvh@sha256:") and len(i) == len("walk.bvh@sha256:") + 12 for i in ids)
    assert ids[0] != ids[1]
