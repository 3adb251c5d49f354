"""Fixtures of the build tests (stand-ins in stand_ins.py)."""

from __future__ import annotations

from pathlib import Path

import pytest
from stand_ins import tiny_template, write_motion

from mocagen.body.template import save_template


@pytest.fixture(scope="session")
def tiny_template_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("template") / "tiny.npz"
    save_template(tiny_template(), path)
    return path


@pytest.fixture()
def motion_dir(tmp_path: Path) -> Path:
    d = tmp_path / "motions"
    d.mkdir()
    for i, n in enumerate([12, 20, 9, 15, 7]):
        write_motion(d / f"clip_{i:02d}.npz", n, seed=i)
    return d
