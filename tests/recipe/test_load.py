"""Recipe loading: types, unknown keys with suggestions, overrides, hash."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from mocagen.errors import RecipeError
from mocagen.recipe import load_recipe, recipe_from_dict, recipe_hash

BASE = {"sources": {"motions": "data/*.bvh", "identities": {"random": 16}}}


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "r.yaml"
    p.write_text(text)
    return p


def test_defaults_and_types(tmp_path: Path) -> None:
    p = _write(tmp_path, "sources: {motions: 'a/*.bvh', identities: bank.csv}\nrender: {resolution: [512, 512]}\n")
    r = load_recipe(p)
    assert r.render.resolution == (512, 512)
    assert r.sources.motions == ("a/*.bvh",)
    assert r.sources.identities.path == "bank.csv"
    assert r.sampling.shapes_per_sequence == 8
    assert r.sampling.camera.fov_deg == (30.0, 60.0)
    assert r.source_path == str(p)


def test_unknown_key_suggests(tmp_path: Path) -> None:
    p = _write(tmp_path, "sources: {motions: x}\nsampling: {shapes_per_seqence: 3}\n")
    with pytest.raises(RecipeError) as err:
        load_recipe(p)
    msg = str(err.value)
    assert str(p) in msg and "sampling.shapes_per_seqence" in msg
    assert "did you mean 'sampling.shapes_per_sequence'" in msg


def test_unknown_section_lists_choices() -> None:
    with pytest.raises(RecipeError, match="unknown key 'zzz'.*expected one of: name, seed"):
        recipe_from_dict({**BASE, "zzz": 1}, "r.yaml")


@pytest.mark.parametrize(
    ("patch", "needle"),
    [
        ({"render": {"resolution": 512}}, "render.resolution: expected [an int, an int], found 512"),
        ({"seed": "x"}, "seed: expected an int, found 'x'"),
        ({"sampling": {"frame_stride": 0}}, "sampling.frame_stride: expected an int in 1..18000, found 0"),
        ({"parallel": {"backend": "dusk"}}, "did you mean 'dask'"),
        ({"render": {"channels": ["iuv", "deph"]}}, "did you mean 'depth'"),
        ({"output": {"compression": {"codec": "zstdd"}}}, "did you mean 'zstd'"),
        ({"split": {"train_fraction": 1.5}}, "split.train_fraction: expected a number in (0, 1), found 1.5"),
        ({"strict": "yes"}, "strict: expected true/false"),
    ],
)
def test_bad_values(patch: dict, needle: str) -> None:
    raw = {**BASE, **patch}
    with pytest.raises(RecipeError) as err:
        recipe_from_dict(raw, "r.yaml")
    assert needle in str(err.value)
    assert str(err.value).startswith("r.yaml: ")


def test_overrides_and_hash() -> None:
    r0 = recipe_from_dict(BASE, "r.yaml")
    r1 = recipe_from_dict(BASE, "r.yaml", ["render.resolution=[64, 64]", "parallel.workers=7", "sources.identities=bank.npz"])
    assert r1.render.resolution == (64, 64)
    assert r1.parallel.workers == 7
    assert r1.sources.identities.path == "bank.npz"
    # parallel settings and output dir do not change the content hash; resolution does
    r2 = recipe_from_dict(BASE, "r.yaml", ["parallel.workers=7", "output.dir=/tmp/x"])
    assert recipe_hash(r2) == recipe_hash(r0)
    assert recipe_hash(r1) != recipe_hash(r0)
    with pytest.raises(RecipeError, match="unknown key 'render.resolutoin'"):
        recipe_from_dict(BASE, "r.yaml", ["render.resolutoin=[1,2]"])
    with pytest.raises(RecipeError, match="expected KEY=VALUE"):
        recipe_from_dict(BASE, "r.yaml", ["render.resolution"])


def test_range_accepts_scalar_and_rejects_reversed() -> None:
    r = recipe_from_dict({**BASE, "sampling": {"camera": {"fov_deg": 50}}})
    assert r.sampling.camera.fov_deg == (50.0, 50.0)
    with pytest.raises(RecipeError, match="fov_deg: expected \\[lo, hi\\]"):
        recipe_from_dict({**BASE, "sampling": {"camera": {"fov_deg": [60, 40]}}})


def test_yaml_syntax_error_names_line(tmp_path: Path) -> None:
    p = _write(tmp_path, "sources:\n  motions: [a\nseed: 1\n")
    with pytest.raises(RecipeError, match=r"r\.yaml:3:5: not valid YAML \(expected .,. or .\]., but got .:.\)$"):
        load_recipe(p)


def test_identities_exactly_one() -> None:
    with pytest.raises(RecipeError, match="sources.identities: expected exactly one"):
        recipe_from_dict({"sources": {"motions": "x", "identities": {"sample": 3, "random": 3}}})


def test_eval_recipe_renders_with_the_real_proofs_test_bodies() -> None:
    from mocagen.sampling.split import make_split

    root = Path(__file__).resolve().parents[2] / "recipes"
    ev, tr = load_recipe(root / "eval-motion.yaml"), load_recipe(root / "train-cpu-real-data.yaml")
    assert ev.split.test_groups == ("*",) and ev.sources.identities == tr.sources.identities
    ids = [f"id{i:04d}" for i in range(ev.sources.identities.sample or 0)]
    seqs = ["a", "b", "c"]

    def test_bodies(r: Any) -> set[str]:
        plan = make_split(seqs, ids, r.split.train_fraction, 1, r.seed, r.split.train_sequences,
                          r.split.train_identities, r.split.order)  # fmt: skip
        return {i for i, s in zip(ids, plan.identity_split, strict=True) if s == "test"}

    assert len(ids) == 2000 and len(test_bodies(ev)) == 400
    assert test_bodies(ev) == test_bodies(tr)
    assert ev.render.resolution == tr.render.resolution and ev.render.channels == tr.render.channels
    assert (ev.sampling.frame_stride, ev.sampling.max_frames) == (tr.sampling.frame_stride, tr.sampling.max_frames)


@pytest.mark.skipif(not (Path(__file__).resolve().parents[3] / "shared" / "data" / "motion").is_dir(),
                    reason="../shared/data/motion not present")  # fmt: skip
def test_eval_recipe_defaults_to_the_real_proofs_test_sequences(tmp_path: Path) -> None:
    from mocagen.motion.corpus import sequence_group
    from mocagen.pipeline.inputs import resolve_motions

    root = Path(__file__).resolve().parents[2] / "recipes"
    ev = load_recipe(root / "eval-motion.yaml")
    tr = load_recipe(root / "train-cpu-real-data.yaml", ["sources.optional_motions=[]", "sources.fallback_motions=[]"])
    tested = {m.id for m in resolve_motions(tr, tmp_path)
              if sequence_group(tr.split.group_by, m.id, m.path).startswith("other")}  # fmt: skip
    got = {m.id for m in resolve_motions(ev, tmp_path)}
    assert got == tested and len(got) >= 10, sorted(got ^ tested)  # the same ids: the same cameras and frames
    assert all(sequence_group("source", m.id, m.path).startswith("other") for m in resolve_motions(ev, tmp_path))
