"""Parameter types shared by the commands."""

from __future__ import annotations

import os
from typing import Any

import click

from mocagen.files import not_a_file


class InputFile(click.Path):
    """An existing file to read: ``click.Path(exists=True, dir_okay=False)`` that also refuses
    a FIFO, device or socket (opening one to read waits for a writer, or never ends).
    ``dir_okay=True``: a directory is accepted too (a run directory or a dataset)."""

    def __init__(self, dir_okay: bool = False, **kw: Any) -> None:
        super().__init__(exists=True, dir_okay=dir_okay, **kw)

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        rv = super().convert(value, param, ctx)
        found = not_a_file(os.fsdecode(rv))
        if found not in ("a regular file", "a directory"):
            self.fail(f"{os.fsdecode(rv)!r}: expected a regular file, found {found}", param, ctx)
        return rv
