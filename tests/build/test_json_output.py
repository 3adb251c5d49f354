"""``build``, ``inspect`` and ``validate`` with ``--json``: stdout is one JSON document
(run as ``python -m mocagen`` in a subprocess; see tests/cli/test_json.py for the rest)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from stand_ins import smoke_recipe

import mocagen

ROOT = Path(mocagen.__file__).resolve().parents[1]


def _run_json(*args: str) -> tuple[subprocess.CompletedProcess, object]:
    proc = subprocess.run([sys.executable, "-m", "mocagen", *args], capture_output=True, text=True, timeout=300,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc, json.loads(proc.stdout)


def test_build_inspect_validate_print_json(tmp_path: Path, motion_dir: Path, tiny_template_path: Path) -> None:
    recipe = str(smoke_recipe(tmp_path, motion_dir, tiny_template_path))
    _, plan = _run_json("build", recipe, "--dry-run", "--json")
    assert isinstance(plan, dict) and plan["splits"]["train"]["frames"] + plan["splits"]["test"]["frames"] == plan["frames"]
    _, built = _run_json("build", recipe, "--json")  # progress on: it must not reach stdout
    assert isinstance(built, dict) and built["frames"] == plan["frames"] and built["skipped"] == 0
    _, summary = _run_json("inspect", built["out_dir"], "--json")
    assert isinstance(summary, dict) and summary["frames"] == plan["frames"]
    _, findings = _run_json("validate", built["out_dir"], "--json", "--sample", "4")
    assert isinstance(findings, list) and findings and all(f["ok"] for f in findings)
