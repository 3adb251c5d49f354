"""Read-only storage: ``build`` and ``build --dry-run`` into it are refused in one line before
any work; a finished dataset on it is validated, inspected, previewed and read as usual.

Runs as root with real read-only mounts (chmod does not stop root): a tmpfs remounted
read-only, and a read-only bind mount of a finished build. Skipped where mount is refused.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from procs import mocagen_env, run_build

ROOT = Path(__file__).resolve().parents[2]


def _mount(*args: str) -> None:
    res = subprocess.run(["mount", *args], capture_output=True, text=True)
    if res.returncode != 0:
        pytest.skip(f"cannot mount read-only storage (mount {' '.join(args)}: {res.stderr.strip() or 'failed'}; "
                    "needs root)")


@pytest.fixture(scope="module")
def finished(finished_build: tuple[Path, Path, Path]) -> tuple[Path, Path]:
    """(recipe, its finished stub build)."""
    return finished_build[0], finished_build[2]


@pytest.fixture(params=["tmpfs", "bind"])
def readonly(request: pytest.FixtureRequest, tmp_path: Path, finished: tuple[Path, Path]) -> Iterator[
        tuple[Path, Path, Path]]:
    """(recipe, the finished build on writable storage, the same build on read-only storage)."""
    recipe, built = finished
    mnt = tmp_path / "ro"
    mnt.mkdir()
    mounted: list[Path] = []
    try:
        if request.param == "tmpfs":
            _mount("-t", "tmpfs", "-o", "size=16m", "tmpfs", str(mnt))
            mounted.append(mnt)
            shutil.copytree(built, mnt / "out")
            _mount("-o", "remount,ro", str(mnt))
        else:
            (mnt / "out").mkdir()
            _mount("--bind", str(built), str(mnt / "out"))
            mounted.append(mnt / "out")
            _mount("-o", "remount,bind,ro", str(mnt / "out"))
        assert not os.access(mnt / "out", os.W_OK)
        yield recipe, built, mnt / "out"
    finally:
        for m in mounted:
            subprocess.run(["umount", "-l", str(m)], check=False)


def _tree(path: Path) -> list[tuple[str, int]]:
    return sorted((str(p.relative_to(path)), p.stat().st_size) for p in path.rglob("*") if p.is_file())


@pytest.mark.parametrize("dry_run", [False, True], ids=["build", "dry-run"])
@pytest.mark.parametrize("target", ["finished", "new"])
def test_build_into_readonly_storage_is_one_line(readonly: tuple[Path, Path, Path], dry_run: bool, target: str) -> None:
    recipe, _built, ro = readonly
    out = ro if target == "finished" else ro / "new"
    before = _tree(ro)
    res = run_build(str(recipe), "--no-progress", "--set", f"output.dir={out}", *(["--dry-run"] if dry_run else []))
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
    assert lines[0] == (f"error: {recipe}: output.dir: expected a directory mocagen can write, found {out} on a "
                        f"read-only file system{'' if target == 'finished' else f' (at {ro})'}; build into another "
                        "output.dir (a finished dataset on read-only storage is read as is: mocagen validate, "
                        "inspect, preview, open_dataset)")
    assert res.stdout == ""
    assert _tree(ro) == before


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mocagen", *args], capture_output=True, text=True,
                          env=mocagen_env(), cwd=cwd, timeout=300)


def test_finished_dataset_reads_on_readonly_storage(readonly: tuple[Path, Path, Path], tmp_path: Path) -> None:
    from mocagen.shards import open_dataset

    _recipe, built, ro = readonly
    for cmd in (["validate", "--sample", "4"], ["inspect", "--json"]):
        want, got = _cli(*cmd, str(built), cwd=tmp_path), _cli(*cmd, str(ro), cwd=tmp_path)
        assert got.returncode == want.returncode == 0, got.stderr
        assert got.stdout.replace(str(ro), str(built)) == want.stdout
    work = tmp_path / "cwd"
    work.mkdir()
    res = _cli("preview", str(ro), "--n", "4", "--no-shaded", cwd=work)
    assert res.returncode == 0, res.stderr
    png = work / "out-preview.png"
    assert res.stdout == f"wrote {png} (4 frames)\n" and png.stat().st_size > 1000
    assert res.stderr == f"{ro}: read-only; writing the preview to {png} (--out PATH to choose)\n"
    a, b = open_dataset(ro, verify=True), open_dataset(built)
    assert a.splits == b.splits and len(a["train"]) == len(b["train"]) > 0
    n = len(a["train"])
    np.testing.assert_array_equal(a["train"].read_many(range(n))["pose"], b["train"].read_many(range(n))["pose"])
