"""A full disk during a real build is one line naming the file, exit status 1, no
traceback (from the driver or through the joblib workers); published shards stay whole."""

from __future__ import annotations

import json
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest
from procs import run_build, slow_recipe

from mocagen.files import sha256_file


@pytest.fixture()
def small_disk(tmp_path: Path, request: pytest.FixtureRequest) -> Iterator[Path]:
    """``tmp_path/out`` as a tmpfs of ``request.param`` bytes (skipped where mount is refused)."""
    out = tmp_path / "out"
    out.mkdir()
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={request.param}", "tmpfs", str(out)],
                         capture_output=True, text=True)
    if res.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs to fill ({res.stderr.strip() or 'mount failed'}; needs root)")
    try:
        yield out
    finally:
        subprocess.run(["umount", "-l", str(out)], check=False)


@pytest.mark.parametrize(("small_disk", "where"), [(3 << 20, "workers"), (3 << 20, "serial"), (256 << 10, "driver")],
                         indirect=["small_disk"])
def test_disk_full_is_one_line(tmp_path: Path, tiny_template_path: Path, small_disk: Path, where: str) -> None:
    # 3 MB: the clip cache and plan fit, the 12 shards (12.5 MB) do not; 256 KB: the clip
    # cache (~600 KB) written while planning does not fit.
    # serial: the shard is written (and fails) in the driver process itself.
    recipe = slow_recipe(tmp_path, tiny_template_path)
    res = run_build(str(recipe), "--no-progress", *(["--backend", "serial"] if where == "serial" else []))
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert res.returncode == 1, res.stderr
    assert "Traceback" not in res.stderr and len(lines) == 1, res.stderr
    assert lines[0].startswith(f"error: {small_disk}/") and "no space left on device" in lines[0], lines[0]
    shards = small_disk / "shards"
    published = sorted(shards.glob("*.h5")) if shards.is_dir() else []
    named = lines[0].split(": ")[1]
    if where in ("workers", "serial"):
        assert named.startswith(f"{shards}/") and named.endswith(".h5"), lines[0]  # the shard
    else:
        assert named.startswith(f"{small_disk}/inputs/clips/") and named.endswith(".npz"), lines[0]  # the clip cache
    assert not (small_disk / "manifest.json").exists()
    for p in published:  # whatever made it under a final name is whole
        assert json.loads((shards / (p.name + ".json")).read_text())["sha256"] == sha256_file(p)
