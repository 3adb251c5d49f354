"""The builder needs neither torch nor anny: the demo recipe (sampled identities, built-in
motions) builds and validates with both made unimportable."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
# Runs mocagen's CLI with torch, anny and warp unimportable (any attempt raises ImportError).
BLOCKED_MAIN = """
import importlib.abc, sys
class Blocked(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name.partition(".")[0] in ("torch", "anny", "warp"):
            raise ImportError(f"{name} is blocked in this test")
sys.meta_path.insert(0, Blocked())
from mocagen.cli import main
main()
"""

pytestmark = pytest.mark.gl


def _mocagen(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-c", BLOCKED_MAIN, *args], capture_output=True, text=True, env=env, cwd=ROOT)


def test_demo_builds_without_torch_or_anny(tmp_path: Path) -> None:
    from mocagen.errors import RenderError
    from mocagen.render.platforms import get_context

    try:
        get_context()
    except RenderError as exc:
        pytest.skip(f"no off-screen GL: {exc}")
    probe = _mocagen("--version")
    assert probe.returncode == 0, probe.stderr
    out = tmp_path / "demo"
    proc = _mocagen("build", "recipes/demo.yaml", "--no-progress", "--set", f"output.dir={out}",
                    "--set", "sampling.max_frames=2", "--set", "render.resolution=[96, 96]")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "blocked" not in proc.stderr
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["frames"] == 8 * 4 * 2  # 8 clips x 4 bodies x 2 frames
    ids = (out / "plan" / "identities.csv").read_text().splitlines()
    assert len(ids) == 1 + 16 and ids[1].startswith("0,id0000,")
    val = _mocagen("validate", str(out), "--sample", "8")
    assert val.returncode == 0, val.stdout + val.stderr
