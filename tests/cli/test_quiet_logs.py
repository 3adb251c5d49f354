"""stderr holds the progress line and mocagen's own warnings and errors; other libraries'
log records, Python warnings and banners only with --debug; stdout only what a command
promises. Partial files have one name."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def run(code: str, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), *sys.path])}
    env.pop("PYTHONWARNINGS", None)
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code), *args], capture_output=True, text=True,
                          env=env, timeout=300)


_LIBRARIES = """
    import logging, subprocess, sys, warnings
    from mocagen.cli import cli
    debug = sys.argv[1] == "debug"
    try:
        cli.main(args=(["--debug"] if debug else []) + ["inspect", "--help"], standalone_mode=False)
    except SystemExit:
        pass
    logging.getLogger("OpenGL.acceleratesupport").info("No OpenGL_accelerate module loaded")
    logging.getLogger("distributed.core").warning("a library warning record")
    logging.getLogger("mocagen.pipeline.shard_job").warning("our own warning")
    warnings.warn_explicit("A worker stopped while some jobs were given to the executor.", UserWarning,
                           "process_executor.py", 787, module="joblib.externals.loky.process_executor")
    warnings.warn_explicit("our own python warning", UserWarning, "shard_job.py", 1, module="mocagen.pipeline.shard_job")
    sys.stderr.flush()
    # a worker process of a build (loky, dask) inherits the filter
    subprocess.run([sys.executable, "-c", "import warnings; warnings.warn('a worker library warning')"])
"""


def test_third_party_records_and_warnings_only_with_debug() -> None:
    quiet = run(_LIBRARIES, "quiet")
    assert quiet.returncode == 0, quiet.stderr
    assert quiet.stderr.strip().splitlines() == ["our own warning", "shard_job.py:1: UserWarning: our own python warning"]
    loud = run(_LIBRARIES, "debug")
    assert loud.returncode == 0, loud.stderr
    for text in ("No OpenGL_accelerate module loaded", "a library warning record", "our own warning",
                 "A worker stopped while some jobs", "our own python warning", "a worker library warning"):
        assert text in loud.stderr, text


def test_warp_banner_never_on_stdout() -> None:
    pytest.importorskip("anny")
    code = """
        import logging, sys
        logging.basicConfig(level=logging.DEBUG if sys.argv[1] == "debug" else logging.INFO)
        from mocagen.body.anny_source import load_anny
        arrays = load_anny()
        print("vertices", arrays.template_vertices.shape[0])
    """
    quiet = run(code, "quiet")
    assert quiet.returncode == 0, quiet.stderr
    assert re.fullmatch(r"vertices \d+\n", quiet.stdout), quiet.stdout
    assert "Warp" not in quiet.stderr, quiet.stderr
    loud = run(code, "debug")
    assert re.fullmatch(r"vertices \d+\n", loud.stdout), loud.stdout
    assert "Warp" in loud.stderr and "initialized" in loud.stderr


def test_gl_build_and_resume_print_only_their_result(tmp_path: Path, template: object) -> None:  # noqa: ARG001
    """A real GL build (serial: PyOpenGL loads in the driver) and its resume with loky workers."""
    from mocagen.errors import RenderError
    from mocagen.render.platforms import get_context

    try:
        get_context()
    except RenderError as exc:
        pytest.skip(f"no off-screen GL: {exc}")
    out = tmp_path / "smoke"
    base = ["-m", "mocagen", "build", str(ROOT / "recipes" / "smoke.yaml"), "--no-progress",
            "--set", f"output.dir={out}", "--set", "sampling.max_frames=4"]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), *sys.path])}
    for extra in (["--backend", "serial"], ["--workers", "2"]):
        proc = subprocess.run([sys.executable, *base, *extra], capture_output=True, text=True, env=env, timeout=600)
        assert proc.returncode == 0, proc.stderr
        assert proc.stderr == "", proc.stderr
        assert re.fullmatch(r"built \S+: 64 frames in 2 shards, .*\n", proc.stdout), proc.stdout


def test_partial_shard_has_one_incomplete_suffix(tmp_path: Path) -> None:
    from mocagen.shards.writer import ShardWriter

    w = ShardWriter(tmp_path / "train-00000.h5", 8, 8)
    try:
        assert re.fullmatch(r"train-00000\.h5\.\d+-[0-9a-f]{6}\.incomplete", w.tmp_path.name), w.tmp_path.name
        assert [p.name for p in tmp_path.iterdir()] == [w.tmp_path.name]
    finally:
        w.abort()
    assert list(tmp_path.iterdir()) == []
