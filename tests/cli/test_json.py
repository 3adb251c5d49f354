"""``--json`` means JSON: every command with a --json flag prints JSON on stdout and
nothing else (library banners such as Warp's go to stderr). Each command runs in its own
process (``python -m mocagen``), because banners are printed at the fd level too.

The build, inspect and validate commands are tested in tests/build/test_json_output.py."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import click
import cv2
import numpy as np
import pytest

import mocagen
from mocagen.body.template import default_template_path

ROOT = Path(mocagen.__file__).resolve().parents[1]

# Every command with a --json flag, and the test file that parses its output.
JSON_COMMANDS = {
    "template check": "tests/cli/test_json.py",
    "motions inspect": "tests/cli/test_json.py",
    "motions check": "tests/cli/test_json.py",
    "motions stats": "tests/cli/test_json.py",
    "match": "tests/cli/test_json.py",
    "predict": "tests/train/test_predict.py",
    "bench skinning": "tests/cli/test_json.py",
    "bench motion": "tests/cli/test_json.py",
    "bench render": "tests/cli/test_json.py",
    "bench train": "tests/cli/test_json.py",
    "bench build": "tests/cli/test_json.py",
    "bench timeline": "tests/build/test_stages.py",
    "build": "tests/build/test_json_output.py",
    "inspect": "tests/build/test_json_output.py",
    "validate": "tests/build/test_json_output.py",
}


def run_json(*args: str, cwd: Path | None = None, timeout: float = 300) -> tuple[subprocess.CompletedProcess, list]:
    """Run ``python -m mocagen ARGS``; returns the process and its stdout parsed as one
    JSON document, or as JSON lines (a list of documents) when it has several lines of objects."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-m", "mocagen", *args], capture_output=True, text=True, env=env,
                          cwd=cwd, timeout=timeout)  # fmt: skip
    assert proc.stdout.strip(), f"nothing on stdout; stderr: {proc.stderr[-2000:]}"
    try:
        docs = [json.loads(proc.stdout)]
    except json.JSONDecodeError:
        docs = [json.loads(line) for line in proc.stdout.splitlines()]  # JSON lines, or fails naming the bad line
    return proc, docs


def _json_commands(group: click.Group, ctx: click.Context, prefix: str = "") -> set[str]:
    found = set()
    for name in group.list_commands(ctx):
        cmd = group.get_command(ctx, name)
        full = f"{prefix}{name}"
        if isinstance(cmd, click.Group):
            found |= _json_commands(cmd, ctx, full + " ")
        elif cmd is not None and any("--json" in p.opts and getattr(p, "is_flag", False) for p in cmd.params):
            found.add(full)
    return found


def test_every_json_command_is_tested() -> None:
    from mocagen.cli import cli

    with click.Context(cli) as ctx:
        assert _json_commands(cli, ctx) == set(JSON_COMMANDS)


def test_json_output_sends_every_print_to_stderr(tmp_path: Path) -> None:
    code = ("import ctypes, os, sys\n"
            "from mocagen.report.jsonout import JsonOutput\n"
            "print('before')\n"
            "with JsonOutput(True) as out:\n"
            "    print('python banner')\n"
            "    os.write(1, b'fd banner\\n')\n"
            "    ctypes.CDLL(None).printf(b'c banner\\n')\n"
            "    out.emit({'a': 1})\n"
            "    out.emit([2], indent=1)\n"
            "print('after')\n")  # fmt: skip
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})  # fmt: skip
    assert proc.stdout == 'before\n{"a": 1}\n[\n 2\n]\nafter\n'
    assert proc.stderr.split() == ["python", "banner", "fd", "banner", "c", "banner"]


def test_template_check_json_has_no_banner() -> None:
    if not default_template_path().is_file():
        pytest.skip("no cached template")
    proc, (doc,) = run_json("template", "check", "--json", "--n-heldout", "2")
    assert proc.returncode in (0, 1), proc.stderr
    assert {c["name"] for c in doc["checks"]} >= {"joints", "parts"}
    assert doc["ok"] == (proc.returncode == 0)
    assert "Warp" not in proc.stdout


@pytest.fixture(scope="module")
def clips(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("clips")
    from mocagen.motion.synth import write_synth_clips

    write_synth_clips(d)
    return d


def test_motions_inspect_json_lines(clips: Path) -> None:
    proc, docs = run_json("motions", "inspect", str(clips / "walk.bvh"), str(clips / "jump.bvh"), "--json")
    assert proc.returncode == 0, proc.stderr
    assert [Path(d["file"]).name for d in docs] == ["walk.bvh", "jump.bvh"]
    assert all(d["joints"] > 0 and d["frames"] > 0 for d in docs)


def test_motions_check_json_lines(clips: Path, tmp_path: Path) -> None:
    if not default_template_path().is_file():
        pytest.skip("no cached template")
    proc, docs = run_json("motions", "check", str(clips / "walk.bvh"), str(tmp_path / "missing.bvh"), "--json")
    assert proc.returncode == 1  # the missing file
    assert docs[0]["joint_map"] and docs[0]["frames"] > 0
    assert docs[1] == {"file": str(tmp_path / "missing.bvh"), "error": docs[1]["error"], "ok": False}


def test_motions_stats_json(clips: Path, tmp_path: Path) -> None:
    sheet = tmp_path / "stats.png"
    proc, (doc,) = run_json("motions", "stats", f"walks={clips / 'walk.bvh'}", f"jumps={clips / 'jump.bvh'}",
                            "--out", str(sheet), "--json")  # fmt: skip
    assert proc.returncode == 0 and doc["out"] == str(sheet) and sheet.stat().st_size > 20_000
    assert [s["source"] for s in doc["sources"]] == ["walks", "jumps"] and all(s["clips"] == 1 for s in doc["sources"])
    assert 1.0 < doc["sources"][0]["seconds_median"] < 10.0 and "1/1 clips" in proc.stderr


def test_match_json_lines(tmp_path: Path) -> None:
    if not default_template_path().is_file():
        pytest.skip("no cached template")
    img = np.zeros((32, 32, 3), np.uint8)
    img[8:24, 10:20] = (2, 100, 150)  # a patch of part 2
    for name in ("a.png", "b.png"):
        cv2.imwrite(str(tmp_path / name), img)
    proc, docs = run_json("match", str(tmp_path / "a.png"), str(tmp_path / "b.png"), "--json")
    assert proc.returncode == 0, proc.stderr
    assert [Path(d["image"]).name for d in docs] == ["a.png", "b.png"]
    assert docs[0]["people"] == 1 and docs[0]["pairs"] == docs[1]["pairs"] and docs[0]["accepted"] is False


def test_bench_skinning_json() -> None:
    if not default_template_path().is_file():
        pytest.skip("no cached template")
    proc, (doc,) = run_json("bench", "skinning", "--json", "--repeats", "1")
    assert proc.returncode == 0, proc.stderr
    assert doc["vertices"] > 0 and doc["one_frame_ms_per_frame"] > 0


def test_bench_motion_json(clips: Path, tmp_path: Path) -> None:
    (tmp_path / "bvh").mkdir()
    (tmp_path / "bvh" / "walk.bvh").write_bytes((clips / "walk.bvh").read_bytes())
    proc, (rows,) = run_json("bench", "motion", "--json", "--repeats", "1", "--corpus", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    assert [r["case"] for r in rows] == ["largest BVH"] and rows[0]["frames"] > 0


@pytest.mark.gl
def test_bench_render_json() -> None:
    proc, (doc,) = run_json("bench", "render", "--json", "--frames", "2", "--sizes", "32", "--mesh", "synthetic",
                            "--pyrender-frames", "0")  # fmt: skip
    if proc.returncode != 0 and "GL" in proc.stderr:
        pytest.skip(f"no GL: {proc.stderr[-300:]}")
    assert proc.returncode == 0, proc.stderr
    assert doc["vertices"] > 0


def test_bench_train_json(tmp_path: Path) -> None:
    pytest.importorskip("torch")
    proc, (doc,) = run_json("bench", "train", "--json", "--backbone", "tiny", "--batch", "2", "--res", "32",
                            "--render-res", "16", "--repeat", "1", "--loader-batches", "1", "--device", "cpu",
                            cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert isinstance(doc, dict) and doc


@pytest.mark.gl
def test_bench_build_json(tmp_path: Path) -> None:
    if not default_template_path().is_file():
        pytest.skip("no cached template")
    proc, (doc,) = run_json("bench", "build", "--json", "--config", "channels-224", "--workers", "1",
                            "--keep", str(tmp_path / "keep"))  # fmt: skip
    if proc.returncode != 0 and "GL" in proc.stderr:
        pytest.skip(f"no GL: {proc.stderr[-300:]}")
    assert proc.returncode == 0, proc.stderr
    assert [r["config"] for r in doc["results"]] == ["channels-224"] and doc["results"][0]["frames"] > 0
