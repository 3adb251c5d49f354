"""Shared fixtures. The body template is derived once per machine (cached in
MOCAGEN_CACHE) and reused by every test that needs it."""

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
    """The cached body template, built on first use (needs the 'template' extra)."""
    from mocagen.body.template import default_template_path, load_template

    path = default_template_path()
    v1 = path.with_name("template-v1.npz")
    if not path.exists() and v1.exists():  # same body, charts rebuilt in DensePose's layout
        from mocagen.body.atlas import rechart
        from mocagen.body.template import save_template

        save_template(rechart(load_template(v1)), path)
    if not path.exists():
        try:
            from mocagen.body.derive import build_template
        except ImportError as exc:  # pragma: no cover
            pytest.skip(f"no template at {path} and cannot derive one: {exc}")
        build_template(path)
    return load_template(path)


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
