"""Fixtures of the shard tests: one GL smoke build per test run (skipped without GL)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[2]
SMOKE = ROOT / "recipes" / "smoke.yaml"


def build_smoke(out: Path, env_extra: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """recipes/smoke.yaml, 4 frames a clip, 1 serial worker, this checkout's mocagen
    (``env_extra``: environment variables to set for the build)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""), **(env_extra or {})}
    args = [sys.executable, "-m", "mocagen", "build", str(SMOKE), "--no-progress", "--set", f"output.dir={out}",
            "--set", "sampling.max_frames=4", "--workers", "1", "--backend", "serial"]
    proc = subprocess.run(args, capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stderr
    return proc


@pytest.fixture(scope="session")
def smoke_build(tmp_path_factory: pytest.TempPathFactory, template: Any) -> Path:  # noqa: ARG001
    """Output directory of a GL smoke build (56 train + 8 test frames, 2 shards)."""
    from mocagen.errors import RenderError
    from mocagen.render.platforms import get_context

    try:
        get_context()
    except RenderError as exc:
        pytest.skip(f"no off-screen GL: {exc}")
    out = tmp_path_factory.mktemp("smoke") / "smoke"
    build_smoke(out)
    return out


@pytest.fixture(scope="session")
def smoke_builder() -> Any:
    """build_smoke itself, for tests that build under other settings."""
    return build_smoke
