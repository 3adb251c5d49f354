"""Every recipe key is documented in docs/recipes.md, with its default and its bound."""

from __future__ import annotations

import dataclasses
import typing
from pathlib import Path

from mocagen.recipe.schema import IdentitySource, Recipe

RECIPES_DOC = Path(__file__).resolve().parents[2] / "docs" / "recipes.md"


def _keys(tp: type, prefix: str = "") -> list[str]:
    out = []
    hints = typing.get_type_hints(tp)
    for f in dataclasses.fields(tp):
        if f.name == "source_path":
            continue
        key = f"{prefix}{f.name}"
        sub = hints[f.name]
        if dataclasses.is_dataclass(sub) and sub is not IdentitySource:
            out += _keys(sub, key + ".")
        else:
            out.append(key)
    return out


def _key_rows() -> dict[str, list[str]]:
    """The key table of docs/recipes.md: key -> its cells (key, default, allowed, meaning)."""
    rows = {}
    for line in RECIPES_DOC.read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 4 and cells[0].startswith("`"):
            rows.setdefault(cells[0].strip("`"), cells)
    return rows


def test_every_recipe_key_has_a_row_in_docs_recipes() -> None:
    keys = _keys(Recipe)
    assert len(keys) > 30
    rows = _key_rows()
    missing = [k for k in keys if k not in rows]
    assert not missing, f"recipe keys without a row in docs/recipes.md: {missing}"
    assert not [k for k in rows if k not in keys], "rows of docs/recipes.md that are no recipe key"
    assert all(cells[1] for cells in rows.values()), "every key names its default"


def test_every_bound_is_in_the_docs_table() -> None:
    from mocagen.recipe.load import _hint
    from mocagen.recipe.schema import LIMITS

    rows = {key: cells[2] for key, cells in _key_rows().items()}
    worded = {"seed": "`0..2^63-1`", "sources.identities.seed": None, "sources.identities.sample": None,
              "sources.identities.random": None, "sampling.camera.person_px": "`(0, S]`",
              "output.compression.level": "zstd `1..22`, gzip `0..9`, else `0..22`"}
    assert "`1..100000`" in rows["sources.identities"] and "`0..2^63-1`" in rows["sources.identities"]
    for key, bound in LIMITS.items():
        if key in worded:
            assert worded[key] is None or worded[key] in rows[key], key
            continue
        tp = str(_hint(key))
        desc = bound.describe("int" in tp).removeprefix("in ")
        assert f"`{desc}`" in rows[key], (key, desc, rows.get(key))
