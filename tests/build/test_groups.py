"""split.group_by in a build: groups from the corpus layout in plan/sequences.csv, no group
on both sides, validate's split.groups check, recipe validation and the unchanged hash."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
from stand_ins import smoke_recipe, write_motion

from mocagen.errors import RecipeError
from mocagen.pipeline import build
from mocagen.qa.checks import validate_dataset
from mocagen.recipe import load_recipe
from mocagen.recipe.load import recipe_hash

NAMES = ["cmu/01/01_01", "cmu/01/01_02", "cmu/02/02_01", "cmu/02/02_02", "cmu/02/02_03", "cmu/07/07_01",
         "bandai/dataset-1_walk_happy_001", "bandai/dataset-1_walk_sad_001", "bandai/dataset-2_walk_normal_001",
         "bandai/dataset-1_run_happy_001"]  # fmt: skip


@pytest.fixture()
def corpus(tmp_path: Path) -> Path:
    root = tmp_path / "corpora"
    for i, name in enumerate(NAMES):
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        write_motion(root / f"{name}.npz", 6 + i, seed=i)
    return root


def _rows(out: Path) -> list[dict[str, str]]:
    with open(out / "plan" / "sequences.csv", newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.mark.parametrize(("mode", "train_groups", "test_groups"), [
    ("subject", {"bandai:dataset-1_run", "bandai:dataset-1_walk", "bandai:dataset-2_walk", "cmu:01"}, {"cmu:02", "cmu:07"}),
    ("content", {"bandai:run", "bandai:walk", "cmu:01"}, {"cmu:02", "cmu:07"}),
    ("source", {"bandai"}, {"cmu"}),
])  # fmt: skip
def test_group_by(tmp_path: Path, corpus: Path, tiny_template_path: Path, mode: str, train_groups: set[str],
                  test_groups: set[str]) -> None:  # fmt: skip
    recipe = load_recipe(smoke_recipe(tmp_path, corpus, tiny_template_path, **{
        "sources.motions": str(corpus / "**" / "*.npz"), "split.group_by": mode, "split.train_fraction": 0.5}))
    build(recipe, progress=False)
    rows = _rows(tmp_path / "out")
    assert len(rows) == 10
    side = {s: {r["group"] for r in rows if r["split"] == s} for s in ("train", "test")}
    assert side == {"train": train_groups, "test": test_groups}
    findings = {f.check: f for f in validate_dataset(tmp_path / "out")}
    assert findings["split.groups"].ok, findings["split.groups"].detail
    assert f"groups test: {len(test_groups)}, train: {len(train_groups)}" in findings["split.groups"].detail


def test_validate_finds_a_group_on_both_sides(tmp_path: Path, corpus: Path, tiny_template_path: Path) -> None:
    recipe = load_recipe(smoke_recipe(tmp_path, corpus, tiny_template_path, **{
        "sources.motions": str(corpus / "**" / "*.npz"), "split.group_by": "subject"}))
    build(recipe, progress=False)
    path = tmp_path / "out" / "plan" / "sequences.csv"
    rows = _rows(tmp_path / "out")
    test_row = next(r for r in rows if r["split"] == "test")
    test_row["group"] = next(r["group"] for r in rows if r["split"] == "train")
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    found = {f.check: f for f in validate_dataset(tmp_path / "out")}["split.groups"]
    assert not found.ok and "test/train share 1 groups" in found.detail


def test_test_groups_and_errors(tmp_path: Path, corpus: Path, tiny_template_path: Path) -> None:
    over = {"sources.motions": str(corpus / "**" / "*.npz"), "split.group_by": "source", "split.test_groups": ["bandai"]}
    build(load_recipe(smoke_recipe(tmp_path, corpus, tiny_template_path, **over)), progress=False)
    assert {r["id"].split("/")[0] for r in _rows(tmp_path / "out") if r["split"] == "test"} == {"bandai"}
    bad = smoke_recipe(tmp_path, corpus, tiny_template_path, **{"split.group_by": "actor"})
    with pytest.raises(RecipeError, match="split.group_by"):
        load_recipe(bad)
    one = smoke_recipe(tmp_path, corpus, tiny_template_path, **{
        "sources.motions": str(corpus / "cmu" / "02" / "*.npz"), "split.group_by": "subject",
        "output.dir": str(tmp_path / "one")})
    with pytest.raises(RecipeError, match="expected at least 2 groups to split, found 1 \\('cmu:02' holds all 3"):
        build(load_recipe(one), progress=False, dry_run=True)


def test_every_group_in_test_is_an_evaluation_set(tmp_path: Path, corpus: Path, tiny_template_path: Path) -> None:
    from mocagen.shards import open_dataset

    over = {"sources.motions": str(corpus / "cmu" / "**" / "*.npz"), "split.group_by": "source",
            "split.test_groups": ["*"]}  # fmt: skip
    build(load_recipe(smoke_recipe(tmp_path, corpus, tiny_template_path, **over)), progress=False)
    rows = _rows(tmp_path / "out")
    assert len(rows) == 6 and {r["split"] for r in rows} == {"test"}
    ds = open_dataset(tmp_path / "out")
    assert ds.splits == ["test"] and len(ds["test"]) > 0  # no train split at all
    assert {f.check for f in validate_dataset(tmp_path / "out") if not f.ok} == set()


def test_hash_without_groups_is_unchanged(tmp_path: Path, corpus: Path, tiny_template_path: Path) -> None:
    plain = load_recipe(smoke_recipe(tmp_path, corpus, tiny_template_path))
    none = load_recipe(smoke_recipe(tmp_path, corpus, tiny_template_path, **{"split.group_by": "none"}))
    grouped = load_recipe(smoke_recipe(tmp_path, corpus, tiny_template_path, **{"split.group_by": "subject"}))
    assert recipe_hash(plain) == recipe_hash(none) != recipe_hash(grouped)
