"""The render benchmark's pieces run (structure only: tests never time anything)."""

from __future__ import annotations

import numpy as np
import pytest


def test_synthetic_bench_mesh() -> None:
    from mocagen.bench.render import _mesh, _poses

    m = _mesh("synthetic")
    assert 27000 <= len(m["faces"]) <= 28500  # about the body's triangle count
    assert m["face_parts"].min() >= 1 and m["face_parts"].max() <= 24
    assert m["corner_uv"].shape == (len(m["faces"]), 3, 2)
    poses = _poses(m["vertices"], 4)
    assert len(poses) == 4 and np.allclose(poses[0], m["vertices"], atol=1e-6)
    assert not np.allclose(poses[1], poses[0])


@pytest.mark.gl
def test_bench_worker_reports_split(gl_context) -> None:
    from mocagen.bench.render import _worker

    out = _worker("synthetic", 64, 3, True)
    assert out["frames"] == 3 and out["platform"] in ("egl", "osmesa")
    assert {"upload_ms", "draw_ms", "readback_ms"} <= set(out)
    assert all(out[k] > 0 for k in ("upload_ms", "draw_ms", "readback_ms"))
