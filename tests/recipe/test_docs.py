"""Every recipe key is documented in the README's build section."""

from __future__ import annotations

import dataclasses
import typing
from pathlib import Path

from mocagen.recipe.schema import IdentitySource, Recipe

README = Path(__file__).resolve().parents[2] / "README.md"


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


def test_every_recipe_key_is_in_the_readme() -> None:
    text = README.read_text()
    section = text[text.index("<!-- section:build -->") : text.index("<!-- /section:build -->")]
    keys = _keys(Recipe)
    assert len(keys) > 30
    missing = [k for k in keys if f"`{k}`" not in section]
    assert not missing, f"recipe keys not documented in README (build section): {missing}"


def test_every_bound_is_in_the_readme_table() -> None:
    from mocagen.recipe.load import _hint
    from mocagen.recipe.schema import LIMITS

    text = README.read_text()
    rows = {}
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if len(cells) == 4 and cells[0].startswith("`"):
            rows.setdefault(cells[0].strip("`"), cells[2])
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
