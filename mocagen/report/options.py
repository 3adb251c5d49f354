"""Option types of the command line (cli/ and bench/) that click's own lack."""

from __future__ import annotations

import math
from typing import Any

import click


class FiniteRange(click.FloatRange):
    """``click.FloatRange`` that refuses NaN (which compares false with both bounds, so
    ``FloatRange`` passes it) and infinities."""

    name = "finite float range"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        out = super().convert(value, param, ctx)
        if not math.isfinite(out):
            self.fail(f"expected a finite number in {self._describe_range()}, found {value!r}", param, ctx)
        return out
