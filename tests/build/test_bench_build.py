"""The build benchmark's measurement loop (structure and accounting only: tests never time anything)."""

from __future__ import annotations

import pytest

from mocagen.bench import build as bench_build
from mocagen.errors import RenderError
from mocagen.motion.synth import write_synth_clips


@pytest.mark.gl
def test_run_config_repeats_fresh_builds_and_accounts_bytes(tmp_path, tiny_template_path, monkeypatch) -> None:
    from mocagen.render.platforms import get_context

    try:
        get_context()
    except RenderError as exc:
        pytest.skip(f"no off-screen GL platform here: {exc}")
    cfg = {"workers": 1, "size": 64, "channels": ["iuv"], "shapes": 1, "max_frames": 5}
    monkeypatch.setitem(bench_build.CONFIGS, "tiny", cfg)
    motions = tmp_path / "motions"
    motions.mkdir()
    write_synth_clips(motions)
    r = bench_build.run_config("tiny", tmp_path, str(tiny_template_path), motions, repeat=2)
    n_clips = len(list(motions.glob("*.bvh")))
    assert r["frames"] == 5 * n_clips  # one shape per sequence, 5 frames each
    assert len(r["frames_per_s_runs"]) == 2 and all(v > 0 for v in r["frames_per_s_runs"])
    assert min(r["frames_per_s_runs"]) <= r["frames_per_s"] <= max(r["frames_per_s_runs"])
    by_field = r["bytes_per_frame_by_field"]
    assert by_field["iuv"] > 0 and by_field["pose"] > 0
    assert 0 < sum(by_field.values()) <= r["bytes_per_frame"]  # the rest: HDF5 metadata
    assert 0.0 < r["foreground_fraction"] < 1.0
