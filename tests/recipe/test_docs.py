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
