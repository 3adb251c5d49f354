"""Per-stage timings, driver memory and the frames/s timeline in build_log.json, and
``--shards`` slices that give the same shard bytes as a whole build."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from stand_ins import smoke_recipe

from mocagen.errors import RecipeError
from mocagen.files import sha256_file
from mocagen.pipeline import TIMELINE_NAME, build
from mocagen.recipe import load_recipe

STAGES = {"template", "motions", "identities", "probe", "plan", "tolerances", "write_plan", "render", "manifest"}


def test_build_log_has_every_stage_and_a_timeline(tmp_path: Path, motion_dir: Path, tiny_template_path: Path) -> None:
    res = build(load_recipe(smoke_recipe(tmp_path, motion_dir, tiny_template_path)), progress=False)
    log = json.loads((tmp_path / "out" / "build_log.json").read_text())
    assert set(log["stages"]) == STAGES and set(res.stages) == STAGES
    assert all(v >= 0 for v in log["stages"].values()) and log["stages"]["render"] > 0
    assert sum(log["stages"].values()) <= log["seconds"] + 0.05  # stages are parts of the wall time
    assert 20 < log["driver_max_rss_mb"] < 2048
    assert set(log["shard_seconds"]) == {s["name"] for s in res.manifest["shards"]}
    rows = list(csv.DictReader(open(tmp_path / "out" / TIMELINE_NAME)))
    assert len(rows) >= 2 and int(rows[-1]["frames_rendered"]) == res.manifest["frames"] == 2 * (6 + 10 + 5 + 8 + 4)
    assert [float(r["unix_s"]) for r in rows] == sorted(float(r["unix_s"]) for r in rows)


def test_a_slice_builds_only_its_shards_with_the_same_bytes(tmp_path: Path, motion_dir: Path, tiny_template_path: Path) -> None:
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    whole = build(load_recipe(smoke_recipe(tmp_path / "a", motion_dir, tiny_template_path)), progress=False)
    names = [s["name"] for s in whole.manifest["shards"]]
    assert len(names) >= 4
    part = load_recipe(smoke_recipe(tmp_path / "b", motion_dir, tiny_template_path))
    res = build(part, progress=False, only=(names[1].removesuffix(".h5"), "test-*"))
    out = tmp_path / "b" / "out"
    built = sorted(p.name for p in (out / "shards").glob("*.h5"))
    assert built == sorted([names[1]] + [n for n in names if n.startswith("test-")])
    assert res.manifest is None and not (out / "manifest.json").exists()
    for n in built:
        assert sha256_file(out / "shards" / n) == sha256_file(tmp_path / "a" / "out" / "shards" / n), n
    res = build(part, progress=False)  # the rest, reusing the slice
    assert res.manifest == whole.manifest
    assert res.frames_rendered == whole.manifest["frames"] - sum(
        s["num_frames"] for s in whole.manifest["shards"] if s["name"] in built)


def test_a_slice_matching_nothing_is_one_line(tmp_path: Path, motion_dir: Path, tiny_template_path: Path) -> None:
    with pytest.raises(RecipeError, match=r"--shards: expected patterns matching planned shards .*found none matching val-\*"):
        build(load_recipe(smoke_recipe(tmp_path, motion_dir, tiny_template_path)), progress=False, only=("val-*",))
    assert not (tmp_path / "out" / "plan").exists()  # refused before the plan is written


def test_timeline_rates_over_a_killed_and_resumed_build(tmp_path: Path) -> None:
    from click.testing import CliRunner

    from mocagen.bench.timeline import bench, rates

    # run 1 renders 100 frames/s for 20 s and dies; run 2 starts at 100 s, 50 frames/s
    rows = [(0.0, 11, 0), (10.0, 11, 1000), (20.0, 11, 2000), (100.0, 22, 0), (110.0, 22, 500), (125.0, 22, 1250)]
    bins = rates(rows, 10.0)
    assert [b["frames_per_s"] for b in bins] == [100.0, 100.0] + [0.0] * 8 + [50.0, 50.0, 25.0]
    assert bins[0]["runs"] == [11] and bins[10]["runs"] == [22] and bins[5]["runs"] == []
    (tmp_path / "build_timeline.csv").write_text("unix_s,pid,frames_done,frames_rendered\n"
                                                 + "".join(f"{t},{p},{f},{f}\n" for t, p, f in rows))
    res = CliRunner().invoke(bench, [str(tmp_path), "--bin", "10"])
    assert res.exit_code == 0 and "1 = pid 11, 2 = pid 22" in res.output and "  100.0  ####" in res.output
    res = CliRunner().invoke(bench, [str(tmp_path), "--bin", "10", "--json"])
    assert json.loads(res.output)["bins"][11] == {"start_min": 1.83, "frames_per_s": 50.0, "runs": [22]}
    (tmp_path / "build_timeline.csv").write_text("unix_s,pid\n1,2\n")
    res = CliRunner().invoke(bench, [str(tmp_path)])
    assert res.exit_code != 0 and "expected the build timeline" in str(res.exception)
