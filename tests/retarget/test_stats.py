"""Motion statistics (mocagen motions stats): the numbers per source and the sheet."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from mocagen.body.skeleton import JOINT_INDEX
from mocagen.motion.clip import RetargetedClip
from mocagen.retarget.stats import BODY23_NAMES, draw_sheet, pca_embedding, source_stats


def _clip(frames: int, knee_deg: float, speed: float, lift: float) -> RetargetedClip:
    theta = np.zeros((frames, 58, 3), np.float32)
    theta[:, JOINT_INDEX["left_knee"], 0] = np.radians(knee_deg)
    trans = np.zeros((frames, 3), np.float32)
    trans[:, 2] = np.arange(frames) * speed / 30.0
    trans[:, 1] = lift
    return RetargetedClip(theta=theta, root_translation=trans, fps=30.0, coverage=np.ones(58, bool),
                          source_path="x", source_sha256="0", source_fps=30.0, joint_map="t", meta={})  # fmt: skip


def test_numbers_and_sheet(tmp_path: Path) -> None:
    rest = np.zeros((58, 3))
    rest[JOINT_INDEX["pelvis"], 1] = 0.9
    a = source_stats("walks", [_clip(31, 30.0, 1.2, 0.0), _clip(61, 30.0, 1.2, 0.0)], rest)
    b = source_stats("squats", [_clip(91, 120.0, 0.0, -0.4)], rest)
    knee = BODY23_NAMES.index("left_knee")
    assert np.allclose(a.angles_deg[:, knee], 30.0, atol=1e-3) and np.allclose(b.angles_deg[:, knee], 120.0, atol=1e-3)
    assert np.allclose(np.delete(a.angles_deg, knee, axis=1), 0.0)
    assert np.allclose(a.clip_seconds, [1.0, 2.0]) and np.allclose(b.clip_seconds, [3.0])
    assert np.allclose(a.speed_mps, 1.2, atol=1e-4) and np.allclose(b.speed_mps, 0.0)
    assert np.allclose(a.pelvis_height_m, 0.9) and np.allclose(b.pelvis_height_m, 0.5, atol=1e-6)
    emb, share = pca_embedding([a, b])
    assert emb[0].shape == (92, 2) and emb[1].shape == (91, 2) and share[0] > 0.99  # one knee angle apart
    assert abs(emb[0][:, 0].mean() - emb[1][:, 0].mean()) > 1.0
    s = a.summary()
    assert s["clips"] == 2 and s["angle_deg_p5_p95"]["left_knee"] == [30.0, 30.0]  # type: ignore[index]
    out = tmp_path / "sheet.png"
    draw_sheet([a, b], str(out))
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20_000


def test_cli_source_without_files(tmp_path: Path) -> None:
    from mocagen.cli import cli

    res = CliRunner().invoke(cli, ["motions", "stats", f"none={tmp_path}/*.bvh", "--out", str(tmp_path / "s.png")])
    assert res.exit_code == 2 and f"{tmp_path}/*.bvh: expected motion files (.bvh, .fbx, .npz), found none" in res.output
    assert not (tmp_path / "s.png").exists()


def test_cli_generated_set(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import json

    from mocagen.cli import cli

    monkeypatch.setenv("MOCAGEN_CACHE", str(tmp_path / "cache"))
    res = CliRunner().invoke(cli, ["motions", "stats", "gen=builtin:synth:3:7", "--out", str(tmp_path / "s.png"), "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    (gen,) = doc["sources"] if isinstance(doc, dict) else doc
    assert gen["source"] == "gen" and gen["clips"] == 3 and gen["failed"] == 0
    assert sorted(p.name for p in (tmp_path / "cache" / "synth").glob("*/*.bvh")) == [f"synth-7-0000{i}.bvh" for i in range(3)]
