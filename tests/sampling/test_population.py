"""The shipped body population: it belongs to the shipped template, draws are exact
functions of (N, seed), and its bodies look like the adult population it models."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from mocagen.errors import RecipeError
from mocagen.sampling.identities import draw_identities
from mocagen.sampling.population import POPULATION_SIZE, load_population, shape_space_hash

ROOT = Path(__file__).resolve().parents[2]


def test_population_belongs_to_the_shipped_template(template) -> None:  # type: ignore[no-untyped-def]
    pop = load_population()
    assert pop["shape_space_hash"] == shape_space_hash(template)  # drawn on the shipped template's body
    assert pop["template_hash"] == "3fb196ec480f921a052cbcfc3949420e71f867fb5a73abc475c99ea2a71cfeb8"  # its first charts
    assert pop["betas"].shape == (POPULATION_SIZE, 50) and pop["betas"].dtype == np.float32
    assert set(np.unique(pop["sex"])) == {"male", "female"}
    # unit variance per component, as the PCA was fitted (within sampling noise of 20,000 bodies)
    sd = pop["betas"].std(axis=0)
    assert 0.85 < sd[:10].min() and sd[:10].max() < 1.15, sd[:10]
    for sex, (mean, spread) in {"male": (1.7563, 0.0686), "female": (1.6285, 0.0640)}.items():
        s = pop["stature_m"][pop["sex"] == sex]
        assert abs(s.mean() - mean) < 0.02 and abs(s.std() - spread) < 0.25 * spread, (sex, s.mean(), s.std())


def test_draws_are_exact_and_distinct(template) -> None:  # type: ignore[no-untyped-def]
    a = draw_identities(300, 5, template)
    b = draw_identities(300, 5, template)
    assert np.array_equal(a.betas, b.betas) and list(a.ids[:2]) == ["id0000", "id0001"]
    assert len(np.unique(a.meta["population_index"])) == 300
    assert not np.array_equal(draw_identities(300, 6, template).betas, a.betas)


def test_demo_identity_spec_matches_its_draw(template) -> None:  # type: ignore[no-untyped-def]
    spec = json.loads((ROOT / "manifests" / "demo_identities.json").read_text())
    bank = draw_identities(spec["sample"], spec["seed"], template)
    assert spec["template_hash"] == template.content_hash
    assert hashlib.sha256(np.ascontiguousarray(bank.betas).tobytes()).hexdigest() == spec["betas_sha256"]
    assert list(bank.ids) == spec["ids"]


def test_refuses_other_templates_and_oversized_draws(template) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(RecipeError, match="drawn for template 3fb196ec480f, whose shape space template [0-9a-f]{12} does not share"):
        draw_identities(4, 0, dataclasses.replace(template, shape_std=template.shape_std * 2))
    with pytest.raises(RecipeError, match=f"expected 1..{POPULATION_SIZE} bodies .* found {POPULATION_SIZE + 1}"):
        draw_identities(POPULATION_SIZE + 1, 0, template)
