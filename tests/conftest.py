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


@pytest.fixture(scope="session")
def rerecord_shards():
    """A function that rewrites a dataset's manifest records of its shards' metadata digests
    after a test edited their attributes, as a build that wrote them so would have recorded
    them (otherwise every reader refuses the edited shards as damaged)."""
    import json

    from mocagen.shards.integrity import metadata_digest

    def rerecord(out: Path) -> None:
        path = out / "manifest.json"
        m = json.loads(path.read_text())
        for s in m["shards"]:
            s["meta_sha256"] = metadata_digest(out / "shards" / s["name"])
        path.write_text(json.dumps(m, indent=1))

    return rerecord
