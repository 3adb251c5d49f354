"""Build recipes: YAML files mapped onto dataclasses (``mocagen.recipe.schema``),
loaded and validated by ``mocagen.recipe.load``."""

from __future__ import annotations

from mocagen.recipe.load import (
    apply_override,
    load_recipe,
    recipe_from_dict,
    recipe_hash,
    recipe_to_dict,
)
from mocagen.recipe.schema import Recipe

__all__ = ["Recipe", "apply_override", "load_recipe", "recipe_from_dict", "recipe_hash", "recipe_to_dict"]
