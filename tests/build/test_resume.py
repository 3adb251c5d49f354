"""Resume after kill -9 and Dask LocalCluster builds give the shards of a plain run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from stand_ins import smoke_recipe, write_motion

from mocagen.pipeline import build
from mocagen.recipe import load_recipe
from mocagen.shards.writer import sha256_file

MOCAGEN = str(Path(sys.executable).with_name("mocagen"))


def _hashes(out: Path) -> dict[str, str]:
    return {p.name: sha256_file(p) for p in sorted((out / "shards").glob("*.h5"))}


@pytest.fixture()
def long_motions(tmp_path: Path) -> Path:
    d = tmp_path / "long"
    d.mkdir()
    for i in range(6):
        write_motion(d / f"m{i}.npz", 40 + 7 * i, seed=10 + i)
    return d


def test_resume_after_kill_gives_identical_shards(tmp_path: Path, long_motions: Path, tiny_template_path: Path) -> None:
    ref_dir, run_dir = tmp_path / "ref", tmp_path / "run"
    ref_dir.mkdir(), run_dir.mkdir()
    over = {"sampling.frame_stride": 1, "output.shard_size_mb": 0.15}
    build(load_recipe(smoke_recipe(ref_dir, long_motions, tiny_template_path, **over)), progress=False)
    ref = _hashes(ref_dir / "out")
    assert len(ref) >= 6
    path = smoke_recipe(run_dir, long_motions, tiny_template_path, **over)
    shards = run_dir / "out" / "shards"
    proc = subprocess.Popen([MOCAGEN, "build", str(path), "--no-progress"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    killed_with = None
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        done = list(shards.glob("*.h5")) if shards.is_dir() else []
        partial = list(shards.glob("*.incomplete")) if shards.is_dir() else []
        if len(done) >= 2 and partial:
            os.kill(proc.pid, signal.SIGKILL)
            killed_with = (len(done), len(partial))
            break
        time.sleep(0.01)
    proc.wait()
    assert killed_with is not None, "the build finished before it could be killed"
    assert killed_with[0] < len(ref)
    assert not (run_dir / "out" / "manifest.json").exists()
    rerun = subprocess.run([MOCAGEN, "build", str(path), "--no-progress"], capture_output=True, text=True)
    assert rerun.returncode == 0, rerun.stderr
    assert _hashes(run_dir / "out") == ref
    assert not list(shards.glob("*.incomplete"))
    assert (run_dir / "out" / "manifest.json").read_bytes() == (ref_dir / "out" / "manifest.json").read_bytes()


def test_damaged_shard_is_rendered_again(tmp_path: Path, motion_dir: Path, tiny_template_path: Path) -> None:
    path = smoke_recipe(tmp_path, motion_dir, tiny_template_path)
    build(load_recipe(path), progress=False)
    shards = tmp_path / "out" / "shards"
    ref = _hashes(tmp_path / "out")
    damaged, orphan = shards / "train-00000.h5", shards / "test-00000.h5"
    damaged.write_bytes(damaged.read_bytes()[:-100] + b"x" * 100)  # bit rot under the final name
    (shards / "test-00000.h5.json").unlink()  # crash between the rename and the sidecar write
    res = build(load_recipe(path), progress=False)
    assert res.manifest is not None
    only = next(s for s in res.manifest["shards"] if s["name"] == damaged.name)
    assert res.frames_rendered == only["num_frames"]  # just the damaged shard was rendered again
    assert _hashes(tmp_path / "out") == ref
    assert (shards / "test-00000.h5.json").is_file() and orphan.is_file()


def test_dask_scheduler_gives_identical_shards(tmp_path: Path, motion_dir: Path, tiny_template_path: Path) -> None:
    """--scheduler tcp://127.0.0.1:PORT of a LocalCluster on loopback: same manifest and shards."""
    distributed = pytest.importorskip("distributed")
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir(), b.mkdir()
    build(load_recipe(smoke_recipe(a, motion_dir, tiny_template_path)), progress=False)
    rb = load_recipe(smoke_recipe(b, motion_dir, tiny_template_path))
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://127.0.0.1:")
        res = build(rb, scheduler=address, progress=False)
    assert res.manifest is not None
    log = json.loads((b / "out" / "build_log.json").read_text())
    assert log["backend"] == "dask" and log["scheduler"] == address
    assert str(os.getpid()) not in log["max_rss_mb_per_worker"]  # shards were written by the cluster's workers
    assert _hashes(a / "out") == _hashes(b / "out")
    assert (a / "out" / "manifest.json").read_bytes() == (b / "out" / "manifest.json").read_bytes()
