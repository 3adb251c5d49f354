"""validate's visibility check: a flag is accepted either way only inside the stated
band around a joint's depth tolerance, and must be exact everywhere else."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mocagen.qa import gtchecks

MOCAGEN = str(Path(sys.executable).with_name("mocagen"))
SMOKE = Path(__file__).resolve().parents[2] / "recipes" / "smoke.yaml"

pytestmark = pytest.mark.gl


@pytest.fixture(scope="module")
def frame(tmp_path_factory: pytest.TempPathFactory, template):  # type: ignore[no-untyped-def]
    from mocagen.errors import RenderError
    from mocagen.render.platforms import get_context
    from mocagen.shards import open_dataset

    try:
        get_context()
    except RenderError as exc:
        pytest.skip(f"no off-screen GL: {exc}")
    out = tmp_path_factory.mktemp("vis") / "smoke"
    proc = subprocess.run([MOCAGEN, "build", str(SMOKE), "--no-progress", "--set", f"output.dir={out}",
                           "--set", "sampling.max_frames=2", "--workers", "1", "--backend", "serial"],
                          capture_output=True, text=True)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return open_dataset(out)["train"].read(0)


def _wrong(fr, template) -> int:  # type: ignore[no-untyped-def]
    from mocagen.body.lbs import pose_body
    from mocagen.render.groundtruth import joint_part_sets

    parts = joint_part_sets(template.skin_indices, template.skin_weights, template.faces, template.face_parts, template.parents)
    body = pose_body(template, fr["pose"][None], fr["shape"], fr["root_translation"][None])
    tally = gtchecks._Tally()
    gtchecks._pixel_checks(fr, template, body.vertices[0], parts, tally, "train[0]")
    return int(tally.worst["visibility"])


def _gap(fr, template, j: int) -> tuple[float, float, tuple[int, int]]:  # type: ignore[no-untyped-def]
    """Joint j's depth gap to the surface at its pixel, its tolerance, and the pixel."""
    from mocagen.render.groundtruth import joint_depth_tolerance

    tol = joint_depth_tolerance(template.shaped_vertices(fr["shape"]), template.rest_joints(fr["shape"]))[j]
    col, row = np.rint(fr["joints2d"][j]).astype(int)
    return float(fr["joints3d_cam"][j, 2] - fr["depth"][row, col] / 1000.0), float(tol), (row, col)


def test_band_accepts_either_flag_only_near_the_tolerance(frame, template) -> None:  # type: ignore[no-untyped-def]
    fr = {k: np.array(v) for k, v in frame.items()}
    assert _wrong(fr, template) == 0
    vis = fr["joints_vis"].astype(bool)
    near = np.abs(fr["joints2d"][:, None] - fr["joints2d"][None]).max(-1) < 3  # joints sharing a pixel window
    j = next(j for j in np.flatnonzero(vis)
             if j > 0 and near[j].sum() == 1 and _gap(fr, template, j)[1] - _gap(fr, template, j)[0] > 0.01)  # fmt: skip
    flipped = dict(fr, joints_vis=np.where(np.arange(len(vis)) == j, 0, fr["joints_vis"]).astype(np.uint8))
    assert _wrong(flipped, template) == 1  # a visible joint 1 cm inside its tolerance, stored hidden
    gap, tol, (row, col) = _gap(fr, template, j)
    for shift_mm, flag, expected in ((1.0, 0, 0), (1.0, 1, 0), (-1.0, 0, 0), (-1.0, 1, 0), (5.0, 1, 1), (-5.0, 0, 1)):
        # move the surface so the joint's gap is tol + shift (mm): within the +-2 mm band either flag passes
        depth = fr["depth"].astype(np.int64)
        depth[row, col] = round((fr["joints3d_cam"][j, 2] - tol - shift_mm / 1000.0) * 1000.0)
        case = dict(fr, depth=depth.astype(fr["depth"].dtype),
                    joints_vis=np.where(np.arange(len(vis)) == j, flag, fr["joints_vis"]).astype(np.uint8))  # fmt: skip
        assert _wrong(case, template) == expected, (shift_mm, flag, gap, tol)
