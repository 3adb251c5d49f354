"""Fixtures of the retarget tests."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from stand_in import template_file  # noqa: E402


@pytest.fixture(scope="session")
def body(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    """The real template when cached, else the anny-joint stand-in (same rest joints)."""
    from mocagen.body.template import load_template

    return load_template(template_file(tmp_path_factory.mktemp("template")))


@pytest.fixture(autouse=True)
def _private_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Keep the clip cache of each test in its own directory."""
    import mocagen.body.template as tpl

    real = tpl.default_template_path()
    monkeypatch.setenv("MOCAGEN_CACHE", str(tmp_path / "cache"))
    if real.exists():  # keep finding the real template
        monkeypatch.setattr(tpl, "default_template_path", lambda: real)
