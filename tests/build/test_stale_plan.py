"""A plan no shard was published from does not block a corrected rerun into the same
output.dir; a plan with published shards does (mocagen.pipeline.plan.check_existing_plan),
naming what changed, a retargeting change (TRANSFER_VERSION) included: its clips are
retargeted again, never served stale from the output's clip cache."""

from __future__ import annotations

import csv
import importlib
import json
import shutil
from pathlib import Path

import pytest
from stand_ins import smoke_recipe

import mocagen.retarget.cache as clip_cache
from mocagen.errors import MocagenError, ShardError
from mocagen.motion.synth import write_synth_clips
from mocagen.pipeline import build
from mocagen.pipeline.plan import check_existing_plan
from mocagen.recipe import load_recipe
from mocagen.retarget.cache import load_clip
from mocagen.retarget.maps import BUILTIN_MAPS
from mocagen.shards.writer import sha256_file


def test_failed_plan_is_replaced_published_plan_is_kept(tmp_path: Path, motion_dir: Path, tiny_template_path: Path) -> None:
    out = tmp_path / "out"
    # a strict build whose first clip cannot be framed stops before publishing any shard
    bad = smoke_recipe(tmp_path, motion_dir, tiny_template_path, **{"sampling.camera": {"distance_m": 0.2}})
    with pytest.raises(MocagenError, match="strict build"):
        build(load_recipe(bad), strict=True, progress=False)
    old_hash = json.loads((out / "plan" / "plan.json").read_text())["plan_hash"]
    assert not list((out / "shards").glob("*.h5"))
    # the corrected recipe builds into the same directory
    good = smoke_recipe(tmp_path, motion_dir, tiny_template_path)
    res = build(load_recipe(good), progress=False)
    assert res.manifest is not None and res.manifest["frames"] == 2 * (6 + 10 + 5 + 8 + 4)
    new_hash = json.loads((out / "plan" / "plan.json").read_text())["plan_hash"]
    assert new_hash != old_hash and res.manifest["plan_hash"] == new_hash
    shards = len(list((out / "shards").glob("*.h5")))
    assert shards == len(res.manifest["shards"]) > 0
    # now shards are published: another plan is refused, naming the directory and both hashes
    other = smoke_recipe(tmp_path, motion_dir, tiny_template_path, seed=8)
    with pytest.raises(ShardError) as err:
        build(load_recipe(other), progress=False)
    other_hash = build(load_recipe(other), dry_run=True, progress=False).plan.plan_hash
    assert str(err.value) == (f"{out}: holds the build of another plan ({new_hash[:12]} != {other_hash[:12]}: recipe, "
                              f"inputs changed; {shards} shards published); build into a new output.dir "
                              "or delete this one")


def test_stale_manifest_of_a_replaced_plan_is_removed(tmp_path: Path) -> None:
    (tmp_path / "plan").mkdir()
    (tmp_path / "plan" / "plan.json").write_text(json.dumps({"plan_hash": "a" * 64}))
    (tmp_path / "manifest.json").write_text(json.dumps({"plan_hash": "a" * 64, "frames": 0}))
    check_existing_plan(tmp_path, "a" * 64)  # same plan: untouched
    assert (tmp_path / "manifest.json").is_file()
    check_existing_plan(tmp_path, "b" * 64)  # another plan, no shard: its manifest goes
    assert not (tmp_path / "manifest.json").exists()
    (tmp_path / "shards").mkdir()
    (tmp_path / "shards" / "train-00000.h5").write_bytes(b"x")
    with pytest.raises(ShardError, match=r"holds the build of another plan \(aaaaaaaaaaaa != bbbbbbbbbbbb: .*1 shards published"):
        check_existing_plan(tmp_path, "b" * 64)


def test_transfer_version_bump_re_retargets_and_refuses_the_old_dir(
        tmp_path: Path, tiny_template_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:  # fmt: skip
    bvh = tmp_path / "bvh"
    write_synth_clips(bvh)
    calls: list[str] = []
    real = clip_cache.retarget_clip
    monkeypatch.setattr(clip_cache, "retarget_clip", lambda src, *a: calls.append(src.path) or real(src, *a))
    recipe = smoke_recipe(tmp_path, bvh, tiny_template_path, **{"sources.motions": str(bvh / "[jw]*.bvh"),
                                                                 "sampling.max_frames": 4, "sampling.frame_stride": 8})
    out = tmp_path / "out"
    first = build(load_recipe(recipe), progress=False)
    assert first.manifest is not None and len(calls) == 3  # jump, walk, wave
    # the joint map used is recorded per sequence, in the plan and in the manifest
    used = f"mixamo:{BUILTIN_MAPS['mixamo'].digest}"
    with open(out / "plan" / "sequences.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["id"], r["joint_map"]) for r in rows] == [(n, used) for n in ("jump.bvh", "walk.bvh", "wave.bvh")]
    assert first.manifest["sequences"] == [{"index": i, "id": r["id"], "joint_map": used} for i, r in enumerate(rows)]
    shards = {p.name: sha256_file(p) for p in (out / "shards").glob("*.h5")}
    old_hash = first.manifest["plan_hash"]
    # an unchanged rerun reads the cached clips
    assert build(load_recipe(recipe), progress=False).manifest == first.manifest and len(calls) == 3
    # a damaged cache file is a miss: that clip is retargeted again, into the same build
    victim = sorted((out / "inputs" / "clips").glob("*.npz"))[1]
    victim.write_bytes(victim.read_bytes()[:300])
    assert build(load_recipe(recipe), progress=False).manifest == first.manifest and len(calls) == 4
    assert load_clip(victim).num_frames > 0

    transfer = importlib.import_module("mocagen.retarget.transfer")
    old_version, new_version = transfer.TRANSFER_VERSION, str(int(transfer.TRANSFER_VERSION) + 1)
    monkeypatch.setattr(transfer, "TRANSFER_VERSION", new_version)
    with pytest.raises(ShardError) as err:
        build(load_recipe(recipe), progress=False)
    assert len(calls) == 7  # retargeted again, not read from the old cache entries
    new_hash = json.loads((out / "plan" / "plan.json").read_text())["plan_hash"]
    assert new_hash == old_hash  # the old plan stays in place
    new_hash = build(load_recipe(recipe), dry_run=True, progress=False).plan.plan_hash
    assert str(err.value) == (f"{out}: holds the build of another plan ({old_hash[:12]} != {new_hash[:12]}: retargeting "
                              f"(TRANSFER_VERSION {old_version} -> {new_version}) changed; {len(shards)} shards "
                              "published); build into a new output.dir or delete this one")
    # with the shards gone the new plan builds, from clips of the new version
    shutil.rmtree(out / "shards")
    res = build(load_recipe(recipe), progress=False)
    assert res.manifest is not None and res.manifest["plan_hash"] == new_hash != old_hash and len(calls) == 7
    plan = json.loads((out / "plan" / "plan.json").read_text())
    assert plan["transfer_version"] == new_version and plan["plan_hash"] == new_hash
    caches = sorted((out / "inputs" / "clips").glob("*.npz"))
    assert len(caches) == 6 and sorted(load_clip(p).meta["transfer_version"] for p in caches) == [old_version] * 3 + [new_version] * 3
    # the transfer itself did not change, so neither did a single shard byte
    assert {p.name: sha256_file(p) for p in (out / "shards").glob("*.h5")} == shards


def test_a_reader_version_change_is_named() -> None:
    from mocagen.pipeline.plan import _changes

    parts = {"recipe_hash": "r", "template_hash": "t", "transfer_version": "1", "reader_version": "2", "inputs_hash": "i"}
    assert _changes(dict(parts, reader_version="1"), parts) == "motion readers (READER_VERSION 1 -> 2)"
    assert _changes({k: v for k, v in parts.items() if k != "reader_version"}, parts) == "motion readers (READER_VERSION unrecorded -> 2)"


def test_a_ground_version_change_is_named() -> None:
    from mocagen.body.ground import GROUND_VERSION
    from mocagen.pipeline.plan import _changes

    parts = {"recipe_hash": "r", "template_hash": "t", "transfer_version": "1", "reader_version": "1",
             "ground_version": str(GROUND_VERSION), "inputs_hash": "i"}
    assert _changes({k: v for k, v in parts.items() if k != "ground_version"}, parts) == \
        f"grounding (GROUND_VERSION 1 -> {GROUND_VERSION})"
    assert _changes(parts, parts) == "recipe, inputs or template"


def test_a_plan_reads_the_ground_version_when_it_is_made(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    from dataclasses import fields

    from mocagen.body import ground
    from mocagen.pipeline.plan import BuildPlan

    factory = next(f.default_factory for f in fields(BuildPlan) if f.name == "ground_version")
    monkeypatch.setattr(ground, "GROUND_VERSION", 99)
    assert factory() == "99"  # type: ignore[misc]
