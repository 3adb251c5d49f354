"""``mocagen motions``: inspect, convert, check, synth."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from mocagen.cli import cli

_SPEC = importlib.util.spec_from_file_location(
    "stand_in", Path(__file__).resolve().parents[1] / "retarget" / "stand_in.py")  # fmt: skip
assert _SPEC is not None and _SPEC.loader is not None
stand_in = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(stand_in)


@pytest.fixture(scope="module")
def setup(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("motions")
    result = CliRunner().invoke(cli, ["motions", "synth", "--out", str(root / "synth")])
    assert result.exit_code == 0, result.output
    return {"root": root, "synth": root / "synth", "template": stand_in.template_file(root)}


@pytest.fixture(autouse=True)
def _cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MOCAGEN_CACHE", str(tmp_path / "cache"))


def _run(*args: str):  # type: ignore[no-untyped-def]
    return CliRunner().invoke(cli, ["motions", *args])


def test_synth_writes_eight_bvh(setup) -> None:  # type: ignore[no-untyped-def]
    names = sorted(p.stem for p in setup["synth"].glob("*.bvh"))
    assert names == sorted(["walk", "run", "jump", "wave", "squat", "turn", "kick", "sit_to_stand"])


def test_inspect(setup) -> None:  # type: ignore[no-untyped-def]
    walk = str(setup["synth"] / "walk.bvh")
    result = _run("inspect", walk, "--json")
    assert result.exit_code == 0, result.output
    info = json.loads(result.output.strip().splitlines()[-1])
    assert info["joints"] == 25 and info["frames"] == 121 and info["fps"] == pytest.approx(30.0)
    assert info["duration_s"] == pytest.approx(4.0) and info["joint_map"] == "mixamo"
    assert info["unit_scale_m"] == pytest.approx(0.01) and "left_wrist" in info["covered"]
    text = _run("inspect", walk)
    assert "map mixamo" in text.output and "121 frames" in text.output


def test_check_table_and_exit_codes(setup, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    files = [str(p) for p in sorted(setup["synth"].glob("*.bvh"))]
    result = _run("check", *files, "--template", str(setup["template"]), "--json")
    assert result.exit_code == 0, result.output
    rows = [json.loads(line) for line in result.output.strip().splitlines()]
    assert len(rows) == 8 and all(r["ok"] and r["angle_p95_deg"] < 3 and r["nan_count"] == 0 for r in rows)
    bad = tmp_path / "chain.bvh"
    bad.write_text((setup["synth"] / "walk.bvh").read_text().replace("LeftUpLeg", "Thigh_A").replace("RightUpLeg", "Thigh_B"))
    result = _run("check", files[0], str(bad), "--template", str(setup["template"]))
    assert result.exit_code == 1
    assert "chain.bvh" in result.output and "Thigh_A" in result.output and "yes" in result.output


def test_convert_writes_clips_and_lists_failures(setup, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    empty = tmp_path / "empty.bvh"
    empty.write_text("")
    out = tmp_path / "out"
    walk = str(setup["synth"] / "walk.bvh")
    result = _run("convert", walk, str(empty), "--out", str(out), "--template", str(setup["template"]))
    assert result.exit_code != 0
    assert "1 of 2 files failed" in result.output and "empty.bvh" in result.output
    with np.load(out / "walk.npz") as npz:
        assert npz["theta"].shape == (121, 58, 3) and npz["root_translation"].shape == (121, 3)
        assert float(npz["fps"]) == 30.0 and npz["coverage"].sum() >= 20 and str(npz["joint_map"]) == "mixamo"
    ok = _run("convert", walk, "--out", str(out), "--template", str(setup["template"]), "--map", "mixamo")
    assert ok.exit_code == 0, ok.output


def _far_root(walk: Path, dest: Path) -> Path:
    """walk.bvh with the root 1e308 cm away in its first frame (finite, but not in metres squared)."""
    lines = walk.read_text().split("\n")
    row = next(i for i, line in enumerate(lines) if line.strip().startswith("Frame Time")) + 1
    lines[row] = " ".join(["1e308", *lines[row].split()[1:]])
    dest.write_text("\n".join(lines))
    return dest


def test_convert_and_stats_refuse_a_root_beyond_float_range(setup, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    far = _far_root(setup["synth"] / "walk.bvh", tmp_path / "far.bvh")
    out = tmp_path / "out"
    result = _run("convert", str(far), "--out", str(out), "--template", str(setup["template"]))
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {far}:") and "(frame 1, value 1), found '1e308'" in lines[0], lines
    assert not out.exists()
    (tmp_path / "src").mkdir()
    _far_root(setup["synth"] / "walk.bvh", tmp_path / "src" / "far.bvh")
    (tmp_path / "src" / "run.bvh").write_text((setup["synth"] / "run.bvh").read_text())
    result = _run("stats", str(tmp_path / "src"), "--out", str(tmp_path / "s.png"), "--template", str(setup["template"]), "--json")
    assert result.exit_code == 0, result.output
    assert f"skipped: {tmp_path / 'src' / 'far.bvh'}:" in result.output
    (summary,) = json.loads(result.output.strip().splitlines()[-1])["sources"]
    assert summary["clips"] == 1 and summary["failed"] == 1 and "nan" not in result.output.lower()


def test_convert_refuses_a_non_finite_retargeted_clip(setup, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:  # type: ignore[no-untyped-def]
    """Whatever makes a retargeted clip non-finite, convert writes nothing and names the file and the frame."""
    import mocagen.retarget.cache as cache

    real = cache.retarget_file

    def broken(*args, **kwargs):  # type: ignore[no-untyped-def]
        clip = real(*args, **kwargs)
        clip.root_translation[7] = np.inf
        return clip

    monkeypatch.setattr(cache, "retarget_file", broken)
    walk, out = setup["synth"] / "walk.bvh", tmp_path / "out"
    result = _run("convert", str(walk), "--out", str(out), "--template", str(setup["template"]))
    assert result.exit_code == 2
    assert result.output == (f"error: {walk}:frame 7: expected a finite retargeted motion (theta, root_translation), "
                             "found NaN or infinite values in 1 of 121 frames at 30 fps\n")
    assert not out.exists()
