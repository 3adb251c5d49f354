"""Length units of motion files: candidates, inference from body height, validation."""

from __future__ import annotations

import math

import numpy as np

from mocagen.errors import RecipeError

# CMU mocap (and files derived from it) use 1 unit = 1/0.45 inch (the ASF "length 0.45").
CMU_UNIT_M = 2.54 / 100.0 / 0.45

# name -> metres per file unit, the choices the height inference considers.
UNIT_CANDIDATES: dict[str, float] = {
    "mm": 0.001,
    "cm": 0.01,
    "inch": 0.0254,
    "cmu": CMU_UNIT_M,
    "m": 1.0,
}

TYPICAL_HEIGHT_M = 1.7
PLAUSIBLE_HEIGHT_M = (1.0, 2.3)


def check_unit_scale(unit_scale: float | None, what: str = "unit_scale") -> float | None:
    """Return ``unit_scale`` as a float, or raise RecipeError unless it is None or > 0."""
    if unit_scale is None:
        return None
    try:
        value = float(unit_scale)
    except (TypeError, ValueError):
        raise RecipeError(f"{what}: expected metres per file unit (a number > 0), got {unit_scale!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise RecipeError(f"{what}: expected metres per file unit (a number > 0), got {unit_scale!r}")
    return value


def vertical_extent(points: np.ndarray, up: int = 1) -> float:
    """Median over frames of (max - min) along axis ``up`` of points (T, N, 3)."""
    if points.size == 0:
        return 0.0
    ext = points[..., up].max(axis=1) - points[..., up].min(axis=1)
    return float(np.median(ext))


def infer_unit_scale(height_units: float) -> tuple[float, str]:
    """Pick the candidate unit that makes a body of ``height_units`` closest to 1.7 m
    (in log ratio). Returns (metres per unit, unit name); ("m") if height is unusable."""
    if not math.isfinite(height_units) or height_units <= 0:
        return 1.0, "m"
    name = min(UNIT_CANDIDATES, key=lambda k: abs(math.log(height_units * UNIT_CANDIDATES[k] / TYPICAL_HEIGHT_M)))
    return UNIT_CANDIDATES[name], name


def plausible_height(height_m: float) -> bool:
    """True when a human body height in metres lies in PLAUSIBLE_HEIGHT_M."""
    return PLAUSIBLE_HEIGHT_M[0] <= height_m <= PLAUSIBLE_HEIGHT_M[1]
