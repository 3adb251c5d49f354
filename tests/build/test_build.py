"""End-to-end builds with the stand-in template and the stub renderer: counts, split
disjointness, manifest hashes, ground-truth consistency, determinism across worker
counts, bad inputs, plan mismatch, dry run."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import h5py
import hdf5plugin  # noqa: F401
import numpy as np
import pytest
from stand_ins import smoke_recipe

from mocagen.cli.build import skip_line
from mocagen.errors import InputFileError, ShardError
from mocagen.files import sha256_file
from mocagen.pipeline import build
from mocagen.recipe import load_recipe

MOCAGEN = str(Path(sys.executable).with_name("mocagen"))


def _hashes(out: Path) -> dict[str, str]:
    return {p.name: sha256_file(p) for p in sorted((out / "shards").glob("*.h5"))}


def test_build_counts_manifest_and_gt(tmp_path: Path, motion_dir: Path, tiny_template_path: Path) -> None:
    recipe = load_recipe(smoke_recipe(tmp_path, motion_dir, tiny_template_path))
    res = build(recipe, progress=False)
    m = res.manifest
    assert m is not None and not res.skipped
    # 5 motions of 12, 20, 9, 15, 7 frames, stride 2 -> 6, 10, 5, 8, 4 frames; 2 identities each
    # train_fraction 0.6 -> 3 train sequences (ids sorted: clip_00..02), 2 test; 6 identities -> 3 / 3
    assert m["splits"]["train"]["frames"] == 2 * (6 + 10 + 5)
    assert m["splits"]["test"]["frames"] == 2 * (8 + 4)
    assert m["splits"]["train"]["sequences"] == [0, 1, 2] and m["splits"]["test"]["sequences"] == [3, 4]
    assert not set(m["splits"]["train"]["identities"]) & set(m["splits"]["test"]["identities"])
    assert m["splits"]["train"]["clips"] == 6 and m["splits"]["test"]["clips"] == 4
    for s in m["shards"]:
        assert sha256_file(res.out_dir / "shards" / s["name"]) == s["sha256"]
    for name in ("recipe.json", "sequences.csv", "identities.csv", "identities.npz", "shards.json", "plan.json"):
        assert (res.out_dir / "plan" / name).is_file()
    header, *rows = list(csv.reader((res.out_dir / "plan" / "sequences.csv").read_text().splitlines()))
    assert header[-3:] == ["path", "joint_map", "group"] and len(rows) == 5
    assert [r[-2] for r in rows] == ["pre-retargeted"] * 5 and [r[-1] for r in rows] == [r[1] for r in rows]  # group: the id
    assert [q["joint_map"] for q in m["sequences"]] == ["pre-retargeted"] * 5
    assert not list((res.out_dir / "shards").glob("*.incomplete"))
    with h5py.File(res.out_dir / "shards" / "train-00000.h5", "r") as f:
        assert f.attrs["split"] == "train" and f.attrs["template_hash"] == m["template_hash"]
        n = int(f["clips/num_frames"][0])
        np.testing.assert_array_equal(f["frame_index"][:n], np.arange(0, 2 * n, 2))
        jw, jc, R, t = f["joints3d_world"][:], f["joints3d_cam"][:], f["R"][:], f["t"][:]
        np.testing.assert_allclose(np.einsum("nab,njb->nja", R, jw) + t[:, None], jc, atol=1e-5)
        K, j2 = f["K"][:], f["joints2d"][:]
        proj = np.einsum("nab,njb->nja", K, jc)
        np.testing.assert_allclose(proj[..., :2] / proj[..., 2:], j2, atol=1e-3)
        assert f["weak_persp_residual"][:].max() < 3.0  # px: the body is far, weak perspective fits
        assert 0 < f["joints_vis"][:].mean() <= 1
        # the person fills about person_px (150..180 of 224 -> 32..39 of 48 px) of the frame
        fg = (f["iuv"][:, :, :, 0] > 0).any(axis=2).sum(axis=1)
        assert (fg > 15).all() and (fg < 48).all()


def test_same_shards_whatever_the_workers(tmp_path: Path, motion_dir: Path, tiny_template_path: Path) -> None:
    a = tmp_path / "a"
    b = tmp_path / "b"
    a.mkdir(), b.mkdir()
    ra = load_recipe(smoke_recipe(a, motion_dir, tiny_template_path))
    rb = load_recipe(smoke_recipe(b, motion_dir, tiny_template_path, **{"parallel.workers": 2, "parallel.backend": "local"}))
    build(ra, progress=False)
    build(rb, progress=False)
    assert _hashes(a / "out") == _hashes(b / "out") and len(_hashes(a / "out")) >= 4
    assert (a / "out" / "manifest.json").read_bytes() == (b / "out" / "manifest.json").read_bytes()


def test_bad_inputs_skipped_or_fatal(tmp_path: Path, motion_dir: Path, tiny_template_path: Path) -> None:
    (motion_dir / "broken.npz").write_bytes(b"not a zip file")
    np.savez(motion_dir / "wrong.npz", theta=np.zeros((5, 57, 3)), root_translation=np.zeros((5, 3)), fps=30.0)
    path = smoke_recipe(tmp_path, motion_dir, tiny_template_path)
    proc = subprocess.run([MOCAGEN, "build", str(path), "--no-progress"], capture_output=True, text=True)
    assert proc.returncode == 3, proc.stderr
    m = json.loads((tmp_path / "out" / "manifest.json").read_text())
    reasons = {Path(s["input"]).name: s["reason"] for s in m["skipped"]}
    assert set(reasons) == {"broken.npz", "wrong.npz"}
    assert "theta: expected shape (T, 58, 3)" in reasons["wrong.npz"] and "(5, 57, 3)" in reasons["wrong.npz"]
    assert m["splits"]["train"]["sequences"] == [0, 1, 2]  # the 5 good clips are still planned
    strict_out = tmp_path / "strict"
    proc = subprocess.run([MOCAGEN, "build", str(path), "--strict", "--no-progress", "--set", f"output.dir={strict_out}"],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and "broken.npz" in proc.stderr
    assert not (strict_out / "shards").exists() and not (strict_out / "manifest.json").exists()


def test_other_plan_is_refused_and_dry_run_writes_nothing(tmp_path: Path, motion_dir: Path, tiny_template_path: Path) -> None:
    path = smoke_recipe(tmp_path, motion_dir, tiny_template_path)
    dry = build(load_recipe(path), dry_run=True, progress=False)
    assert dry.manifest is None and dry.plan.frames() == 2 * (6 + 10 + 5 + 8 + 4)
    assert not (tmp_path / "out" / "plan").exists() and not (tmp_path / "out" / "shards").exists()
    build(load_recipe(path), progress=False)
    with pytest.raises(ShardError, match="holds the build of another plan"):
        build(load_recipe(path, ["seed=8"]), progress=False)


def test_strict_build_raises_input_error(tmp_path: Path, motion_dir: Path, tiny_template_path: Path) -> None:
    (motion_dir / "broken.npz").write_bytes(b"\x00" * 10)
    with pytest.raises(InputFileError, match="broken.npz"):
        build(load_recipe(smoke_recipe(tmp_path, motion_dir, tiny_template_path), ["strict=true"]), progress=False)


def test_parallel_probe_keeps_input_order(tmp_path: Path, tiny_template_path: Path) -> None:
    from stand_ins import write_motion

    motions = tmp_path / "many"
    motions.mkdir()
    lengths = [5 + 3 * i for i in range(11)]  # > 8 files: probed on 2 processes
    for i, n in enumerate(lengths):
        write_motion(motions / f"m{i:02d}.npz", n, seed=40 + i)
    r = load_recipe(smoke_recipe(tmp_path, motions, tiny_template_path, **{"parallel.workers": 2, "parallel.backend": "local",
                                                                          "sources.identities": {"random": 8}}))
    plan = build(r, dry_run=True, progress=False).plan
    for s in plan.sequences:
        assert s.sha256 == sha256_file(motions / s.id)
        assert s.clip_frames == lengths[int(s.id[1:3])]
    assert plan.tolerances is not None and plan.tolerances.shape == (8, 58)
    used = {c.identity_index for sh in plan.shards for c in sh.clips}
    assert (plan.tolerances[sorted(used)] >= 0.03).all()


def test_split_lists(tmp_path: Path, motion_dir: Path, tiny_template_path: Path) -> None:
    ref = build(load_recipe(smoke_recipe(tmp_path, motion_dir, tiny_template_path)), dry_run=True, progress=False).plan
    ids = [f"random3-{i:05d}" for i in range(6)]
    lists = {
        "format": "mocagen-split-lists", "version": 1,
        "sequences": {"train": ["clip_03.npz", {"id": "clip_00.npz", "sha256": "0" * 64}, "clip_01.npz"],
                      "test": ["clip_04.npz", "gone.bvh"]},
        "identities": {"train": ids[3:], "test": ids[:2]},
    }  # fmt: skip
    (tmp_path / "split.json").write_text(json.dumps(lists))
    r = load_recipe(smoke_recipe(tmp_path, motion_dir, tiny_template_path, **{"split.lists": str(tmp_path / "split.json")}))
    plan = build(r, dry_run=True, progress=False).plan
    assert {s.id: s.split for s in plan.sequences} == {"clip_01.npz": "train", "clip_03.npz": "train", "clip_04.npz": "test"}
    assert plan.identity_ids == ids[:2] + ids[3:] and plan.identity_split == ["test", "test", "train", "train", "train"]
    reasons = {s["id"]: s["reason"] for s in plan.skipped}
    assert "sha256" in reasons["clip_00.npz"] and "not in the split list" in reasons["clip_02.npz"]
    assert "not among the motion inputs" in reasons["gone.bvh"]
    for sh in plan.shards:
        for c in sh.clips:
            assert plan.identity_split[c.identity_index] == sh.split == plan.sequences[c.sequence_index].split
    assert ref.plan_hash != plan.plan_hash


def test_a_skip_line_names_its_file_once() -> None:
    short = {"input": "/m/a.bvh", "reason": "/m/a.bvh: expected a clip of at least 1 s (sampling.min_clip_s), found 0.17 s"}
    assert skip_line(short) == f"skipped: {short['reason']}"
    frame = {"input": "/m/a.bvh", "reason": "the camera cannot frame the body"}
    assert skip_line(frame) == "skipped: /m/a.bvh: the camera cannot frame the body"


def test_unframeable_clips_are_skipped_or_fatal(tmp_path: Path, motion_dir: Path, tiny_template_path: Path) -> None:
    # a camera 0.2 m from the pelvis cannot frame the body: every clip is skipped at render time
    path = smoke_recipe(tmp_path, motion_dir, tiny_template_path, **{"sampling.camera": {"distance_m": 0.2}})
    proc = subprocess.run([MOCAGEN, "build", str(path), "--no-progress"], capture_output=True, text=True)
    assert proc.returncode == 3, proc.stderr
    m = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert m["frames"] == 0 and len(m["skipped"]) == 10  # 5 sequences x 2 identities
    assert {s["stage"] for s in m["skipped"]} == {"render"} and all("cannot frame" in s["reason"] for s in m["skipped"])
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("skipped: ")]
    assert len(lines) == 10 and all(ln.count(s["input"]) == 1 for ln, s in zip(lines, m["skipped"], strict=True))
    strict_out = tmp_path / "strict"
    proc = subprocess.run([MOCAGEN, "build", str(path), "--strict", "--no-progress", "--set", f"output.dir={strict_out}"],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and "strict build" in proc.stderr
    assert not list((strict_out / "shards").glob("*.h5*"))
