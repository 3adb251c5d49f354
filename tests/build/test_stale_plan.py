"""A plan no shard was published from does not block a corrected rerun into the same
output.dir; a plan with published shards does (mocagen.pipeline.plan.check_existing_plan)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from stand_ins import smoke_recipe

from mocagen.errors import MocagenError, ShardError
from mocagen.pipeline import build
from mocagen.pipeline.plan import check_existing_plan
from mocagen.recipe import load_recipe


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
                              f"inputs or template changed; {shards} shards published); build into a new output.dir "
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
