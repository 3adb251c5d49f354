"""Shared fixtures. Every test that needs the body template uses the shipped one."""

from __future__ import annotations

from pathlib import Path

import pytest

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
MOTION_DIR = SHARED / "data" / "motion"


@pytest.fixture(scope="session")
def shared_motion() -> Path:
    """../shared/data/motion, or skip when it is absent."""
    if not MOTION_DIR.is_dir():
        pytest.skip(f"shared motion corpus not found at {MOTION_DIR}")
    return MOTION_DIR


@pytest.fixture(scope="session")
def template():
    """The shipped body template (mocagen/data/template-v2.npz)."""
    from mocagen.body.template import load_template, shipped_template_path

    return load_template(shipped_template_path())


@pytest.fixture(scope="session")
def gl_context():
    """This process's GL context (mocagen.render.platforms.get_context); skips with the
    reason when no platform works here."""
    from mocagen.errors import RenderError
    from mocagen.render.platforms import get_context

    try:
        return get_context()
    except RenderError as exc:
        pytest.skip(f"no off-screen GL platform here: {exc}")
