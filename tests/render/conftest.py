"""Fixtures of the render tests: a GL context (skips with the reason when no platform
works here) and a synthetic capsule body (render_fakes)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from render_fakes import FakeBody, make_fake_body  # noqa: E402


@pytest.fixture(scope="session")
def gl_context():
    """This process's GL context (mocagen.render.platforms.get_context)."""
    from mocagen.errors import RenderError
    from mocagen.render.platforms import get_context

    try:
        return get_context()
    except RenderError as exc:
        pytest.skip(f"no off-screen GL platform here: {exc}")


@pytest.fixture(scope="session")
def fake_body() -> FakeBody:
    return make_fake_body()
