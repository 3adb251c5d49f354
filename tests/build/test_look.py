"""inspect, validate and preview on a stub-engine build; validate catches damage."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import h5py
import pytest
from stand_ins import smoke_recipe

from mocagen.pipeline import build
from mocagen.recipe import load_recipe

MOCAGEN = str(Path(sys.executable).with_name("mocagen"))


@pytest.fixture()
def built(tmp_path: Path, motion_dir: Path, tiny_template_path: Path) -> Path:
    build(load_recipe(smoke_recipe(tmp_path, motion_dir, tiny_template_path)), progress=False)
    return tmp_path / "out"


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([MOCAGEN, *args], capture_output=True, text=True)


def test_inspect_counts(built: Path) -> None:
    proc = _run("inspect", str(built), "--json")
    assert proc.returncode == 0, proc.stderr
    s = json.loads(proc.stdout)
    assert s["splits"]["train"]["frames"] == 42 and s["splits"]["test"]["frames"] == 24
    assert s["splits"]["train"]["sequences"] == 3 and s["splits"]["test"]["identities"] == 3
    assert s["bytes_per_frame_by_field"]["iuv"] > 0 and "pose" in s["bytes_per_frame_by_field"]
    stored = sum(s["bytes_per_frame_by_field"].values())
    assert stored < s["bytes_per_frame"]  # the rest is HDF5 metadata


def test_validate_passes_then_catches_damage(built: Path) -> None:
    proc = _run("validate", str(built))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "ok   split: disjoint" in proc.stdout and "ok   gt.forward_kinematics" in proc.stdout
    # a shard whose ground truth is altered (manifest hash no longer matches) must fail
    victim = built / "shards" / "train-00001.h5"
    with h5py.File(victim, "r+") as f:
        f["joints2d"][0] = f["joints2d"][0] + 5.0
    proc = _run("validate", str(built))
    assert proc.returncode == 1
    assert "FAIL hashes: train-00001.h5 sha256/size differs" in proc.stdout


def test_validate_detects_inconsistent_gt(built: Path, rerecord_shards) -> None:
    # rewrite the manifest's hash and metadata digest (the edit moves the chunk index) so
    # that only the ground-truth check can catch the edit
    victim = built / "shards" / "test-00000.h5"
    with h5py.File(victim, "r+") as f:
        f["joints2d"][:] = f["joints2d"][:] + 2.0
    from mocagen.files import sha256_file

    m = json.loads((built / "manifest.json").read_text())
    for s in m["shards"]:
        if s["name"] == victim.name:
            s["sha256"], s["bytes"] = sha256_file(victim), victim.stat().st_size
    (built / "manifest.json").write_text(json.dumps(m))
    rerecord_shards(built)
    proc = _run("validate", str(built), "--sample", "200")
    assert proc.returncode == 1
    assert "FAIL gt.joints2d_projection" in proc.stdout and "FAIL schema" not in proc.stdout


def test_preview_sheet_and_gif(built: Path) -> None:
    proc = _run("preview", str(built), "--n", "6", "--gif", "--cols", "3")
    assert proc.returncode == 0, proc.stderr
    img = cv2.imread(str(built / "preview.png"))
    assert img is not None and img.shape[0] == 2 * (48 + 30 + 2)  # 2 rows of IUV + caption
    assert img.shape[1] == 3 * (2 * 48 + 2)  # IUV + shaded view per tile
    assert (built / "preview.gif").stat().st_size > 100
    for bad, says in ((["--set", "seed=3"], "--set: expected a RECIPE to override, found the built dataset"),
                      (["--cols", "0"], "'--cols': 0 is not in the range 1<=x<=64"), (["--n", "0"], "'--n': 0 is not in the range")):
        proc = _run("preview", str(built), *bad, "--out", str(built / "bad.png"))
        assert proc.returncode == 2 and says in proc.stderr, proc.stderr
        assert not (built / "bad.png").exists()


def test_preview_recipe_renders_without_building(tmp_path: Path, motion_dir: Path, tiny_template_path: Path) -> None:
    recipe = smoke_recipe(tmp_path, motion_dir, tiny_template_path)
    png = tmp_path / "sheet.png"
    proc = _run("preview", str(recipe), "--n", "4", "--cols", "2", "--out", str(png))
    assert proc.returncode == 0, proc.stderr
    img = cv2.imread(str(png))
    assert img.shape == (2 * (48 + 30 + 2), 2 * (2 * 48 + 2), 3)
    assert not (tmp_path / "out" / "shards").exists() and not (tmp_path / "out" / "manifest.json").exists()


def test_preview_paints_frames_with_a_texture_atlas(built: Path, tmp_path: Path) -> None:
    """--texture: a panel per tile painted from a 6 x 4 chart atlas (here one flat colour a
    part, so every body pixel shows its part's colour); a wrong atlas is one line."""
    import numpy as np

    atlas = np.zeros((6 * 20, 4 * 20, 3), np.uint8)
    for p in range(1, 25):
        r, c = (p - 1) % 6, (p - 1) // 6
        atlas[20 * r:20 * r + 20, 20 * c:20 * c + 20] = (10 * p, 255 - 10 * p, 7 * p)
    cv2.imwrite(str(tmp_path / "atlas.png"), atlas)
    png = tmp_path / "painted.png"
    proc = _run("preview", str(built), "--n", "3", "--cols", "3", "--no-shaded", "--texture", str(tmp_path / "atlas.png"),
                "--out", str(png))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    img = cv2.imread(str(png))
    assert img.shape == (48 + 30 + 2, 2 * (2 * 48 + 2), 3)  # one frame a split; IUV + painted panel
    from mocagen.shards.reader import open_dataset

    iuv = open_dataset(built)["test"].read(0, ["iuv"])["iuv"]  # the first tile
    painted = img[:48, 48:96].astype(int)
    body = iuv[..., 0] > 0
    want = np.array([(10 * p, 255 - 10 * p, 7 * p) for p in range(25)])[iuv[..., 0]]
    assert body.sum() > 20 and (painted[body] == want[body]).all() and (painted[~body] == 0).all()
    cv2.imwrite(str(tmp_path / "bad.png"), atlas[:, :70])
    proc = _run("preview", str(built), "--texture", str(tmp_path / "bad.png"), "--out", str(png))
    assert proc.returncode != 0 and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "6 x 4 grid of square charts" in proc.stderr
