"""Fixtures of the render tests (the GL context is tests/conftest.py's): a synthetic
capsule body (render_fakes) and the build tests' cube-per-joint stand-in template
(tests/build/stand_ins.py)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
sys.path.insert(1, str(Path(__file__).parents[1] / "build"))

from render_fakes import FakeBody, make_fake_body  # noqa: E402


@pytest.fixture(scope="session")
def fake_body() -> FakeBody:
    return make_fake_body()


@pytest.fixture(scope="session")
def tiny_template_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from stand_ins import tiny_template

    from mocagen.body.template import save_template

    path = tmp_path_factory.mktemp("template") / "tiny.npz"
    save_template(tiny_template(), path)
    return path
