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

from mocagen.files import sha256_file
from mocagen.pipeline import build
from mocagen.recipe import load_recipe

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


# -- docs/building.md's "Resume" with the real renderer: kill -9 twice, resume; rm a shard, repair --

SMOKE = Path(__file__).resolve().parents[2] / "recipes" / "smoke.yaml"
# 8 sequences x 1 body x 4 frames, one clip a shard: 8 shards of 4 frames.
SMOKE_SET = ["--set", "sampling.max_frames=4", "--set", "sampling.shapes_per_sequence=1", "--set", "output.shard_size_mb=0.1"]


def _smoke(out: Path, **popen: object) -> subprocess.Popen:
    args = [sys.executable, "-m", "mocagen", "build", str(SMOKE), "--no-progress", "--set", f"output.dir={out}",
            *SMOKE_SET, "--workers", "2", "--backend", "local"]
    return subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, **popen)


def _finish(out: Path) -> None:
    proc = _smoke(out)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err


def _kill_after(out: Path, published: int) -> int:
    """Start a build and kill -9 it (driver and workers: its whole process group) once
    ``published`` shards exist under their final names; returns how many there were."""
    shards = out / "shards"
    proc = _smoke(out, start_new_session=True)
    deadline = time.monotonic() + 300
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            done = len(list(shards.glob("*.h5"))) if shards.is_dir() else 0
            if done >= published:
                os.killpg(proc.pid, signal.SIGKILL)
                break
            time.sleep(0.02)
    finally:
        proc.wait()
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # workers that outlived the group kill
        except ProcessLookupError:
            pass
    assert proc.returncode == -signal.SIGKILL, "the build finished before it could be killed"
    return len(list(shards.glob("*.h5")))


@pytest.mark.gl
def test_real_build_killed_twice_resumes_byte_identical(tmp_path: Path, template) -> None:  # noqa: ARG001
    """kill -9 at two points, resume: every shard's sha256 and manifest.json are those of
    an uninterrupted build. A resumed worker reads shards (importing hdf5plugin) before it
    creates its GL context, a fresh one the other way round: the bytes must not care."""
    from mocagen.errors import RenderError
    from mocagen.render.platforms import get_context

    try:
        get_context()
    except RenderError as exc:
        pytest.skip(f"no off-screen GL: {exc}")
    clean, run = tmp_path / "clean", tmp_path / "run"
    _finish(clean)
    ref = _hashes(clean)
    assert len(ref) == 8
    first = _kill_after(run, 2)
    assert 2 <= first < len(ref)
    assert not (run / "manifest.json").exists()
    second = _kill_after(run, first + 2)
    assert first + 2 <= second < len(ref)
    _finish(run)
    assert _hashes(run) == ref
    assert (run / "manifest.json").read_bytes() == (clean / "manifest.json").read_bytes()
    assert not list((run / "shards").glob("*.incomplete"))

    # repair: rm one shard (not the first, so the worker reads others before rendering it)
    victim = sorted(ref)[-1]
    (run / "shards" / victim).unlink()
    _finish(run)
    assert _hashes(run) == ref
    assert (run / "manifest.json").read_bytes() == (clean / "manifest.json").read_bytes()


def test_flipped_shard_fails_validate_with_the_repair_and_the_rerun_repairs_it(
        tmp_path: Path, motion_dir: Path, tiny_template_path: Path) -> None:
    """A byte flipped in the middle of a chunk: the reader names file and dataset, validate
    fails saying which command repairs it, and that command gives the shard back."""
    import h5py

    from mocagen.errors import ShardError
    from mocagen.qa.checks import validate_dataset
    from mocagen.shards.reader import open_dataset

    path = smoke_recipe(tmp_path, motion_dir, tiny_template_path)
    build(load_recipe(path), progress=False)
    out = tmp_path / "out"
    ref = _hashes(out)
    shard = out / "shards" / "train-00000.h5"
    with h5py.File(shard, "r") as f:
        info = f["joints2d"].id.get_chunk_info(0)
    with open(shard, "r+b") as fh:
        fh.seek(info.byte_offset + info.size // 2)
        b = fh.read(1)
        fh.seek(-1, 1)
        fh.write(bytes([b[0] ^ 0xFF]))
    with pytest.raises(ShardError, match=r"train-00000\.h5: dataset 'joints2d' row 0: .*fletcher32"):
        open_dataset(out)["train"].read(0)
    failed = [f for f in validate_dataset(out, sample=4) if not f.ok]
    assert [f.check for f in failed] == ["hashes"]
    assert "train-00000.h5 sha256/size differs" in failed[0].detail
    assert f"repair: run 'mocagen build RECIPE --set output.dir={out}' again" in failed[0].detail
    build(load_recipe(path), progress=False)
    assert _hashes(out) == ref
    assert all(f.ok for f in validate_dataset(out, sample=4))
