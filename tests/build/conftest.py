"""Fixtures of the build tests (stand-ins in stand_ins.py)."""

from __future__ import annotations

from pathlib import Path

import pytest
from procs import run_build
from stand_ins import smoke_recipe, tiny_template, write_motion

from mocagen.body.template import save_template


@pytest.fixture(scope="session")
def tiny_template_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("template") / "tiny.npz"
    save_template(tiny_template(), path)
    return path


def _write_clips(d: Path) -> Path:
    """The five stand-in clips of the build tests (12, 20, 9, 15 and 7 frames), into ``d``."""
    d.mkdir()
    for i, n in enumerate([12, 20, 9, 15, 7]):
        write_motion(d / f"clip_{i:02d}.npz", n, seed=i)
    return d


@pytest.fixture()
def motion_dir(tmp_path: Path) -> Path:
    return _write_clips(tmp_path / "motions")


@pytest.fixture(scope="session")
def finished_build(tmp_path_factory: pytest.TempPathFactory, tiny_template_path: Path) -> tuple[Path, Path, Path]:
    """(recipe, motion folder, output.dir) of one finished stub build, for the tests that
    only read, mount or copy it."""
    base = tmp_path_factory.mktemp("finished")
    recipe = smoke_recipe(base, _write_clips(base / "motions"), tiny_template_path)
    res = run_build(str(recipe), "--no-progress")
    assert res.returncode == 0, res.stderr
    return recipe, base / "motions", base / "out"
