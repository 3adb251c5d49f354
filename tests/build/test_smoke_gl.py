"""recipes/smoke.yaml with the real template and the GL renderer: builds, validates
(every ground-truth check against the pixels), and is identical with 1 or 2 workers."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from mocagen.errors import RenderError
from mocagen.files import sha256_file

MOCAGEN = str(Path(sys.executable).with_name("mocagen"))
SMOKE = Path(__file__).resolve().parents[2] / "recipes" / "smoke.yaml"

pytestmark = pytest.mark.gl


@pytest.fixture(scope="module")
def gl() -> None:
    from mocagen.render.platforms import get_context

    try:
        get_context()
    except RenderError as exc:
        pytest.skip(f"no off-screen GL: {exc}")


def _build(out: Path, *extra: str) -> subprocess.CompletedProcess:
    args = [MOCAGEN, "build", str(SMOKE), "--no-progress", "--set", f"output.dir={out}", "--set", "sampling.max_frames=4", *extra]
    return subprocess.run(args, capture_output=True, text=True)


def test_smoke_builds_and_validates(tmp_path: Path, template, gl) -> None:  # noqa: ARG001
    out = tmp_path / "smoke"
    proc = _build(out, "--workers", "1", "--backend", "serial")
    assert proc.returncode == 0, proc.stderr
    val = subprocess.run([MOCAGEN, "validate", str(out), "--sample", "16"], capture_output=True, text=True)
    assert val.returncode == 0, val.stdout
    for check in ("hashes", "schema", "split", "gt.forward_kinematics", "gt.joints_on_parts", "gt.surface_reprojection", "gt.visibility", "gt.grounding"):
        assert f"ok   {check}" in val.stdout, val.stdout
    import json

    m = json.loads((out / "manifest.json").read_text())
    assert m["splits"]["train"]["frames"] == 7 * 2 * 4 and m["splits"]["test"]["frames"] == 1 * 2 * 4
    two = tmp_path / "smoke2"
    proc = _build(two, "--workers", "2", "--backend", "local")
    assert proc.returncode == 0, proc.stderr
    for s in m["shards"]:
        assert sha256_file(two / "shards" / s["name"]) == s["sha256"], s["name"]
