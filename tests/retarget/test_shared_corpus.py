"""Every shared motion file retargets within mocagen.retarget.check.BOUNDS."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mocagen.errors import DependencyError, InputFileError
from mocagen.motion import load_motion
from mocagen.retarget.check import check_transfer
from mocagen.retarget.transfer import transfer

CORPUS = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "motion"
BVH = sorted(p.relative_to(CORPUS).as_posix() for p in CORPUS.glob("bvh/*/*.bvh") if p.name != "sinusoidal.bvh")
FBX = sorted(p.relative_to(CORPUS).as_posix() for p in CORPUS.glob("fbx/*/*.fbx") if "expected_failure" not in p.parts)
EXPECTED_MAP = {"cmu_mb/01_01.bvh": "cmu_mb", "edge/pfnn_hierarchy.bvh": "cmu_mb", "cmu_max/131_01.bvh": "cmu_max",
                "cmu_max/131_03.bvh": "cmu_max", "misc/Boxing_Toes.bvh": "generic_bvh",
                "edge/bvhio_example.bvh": "generic_uparm"}  # fmt: skip


def _load(path: Path):  # type: ignore[no-untyped-def]
    try:
        return load_motion(path)
    except DependencyError as exc:
        pytest.skip(f"FBX reader dependency missing: {exc}")
    except InputFileError as exc:
        if path.suffix.lower() == ".fbx" and "not implemented" in str(exc):
            pytest.skip("FBX reader not available yet")
        raise


@pytest.mark.parametrize("rel", BVH + FBX)
def test_bounds_on_every_shared_file(shared_motion: Path, body, rel: str) -> None:  # type: ignore[no-untyped-def]
    source = _load(shared_motion / rel)
    tr = transfer(source, body)
    row = check_transfer(tr)
    assert row.nan_count == 0
    assert row.bones >= 11  # the core chains; the collars are calibrated, not matched (retarget/plan.py)
    assert row.angle_median_deg < 1.0, row
    assert row.angle_p95_deg < 3.0, row
    assert row.contact_height_max_cm <= 2.0, row
    assert row.ground_min_cm > -0.5, row  # no sinking: the lowest foot point is the floor
    clip = tr.clip
    assert clip.fps == 30.0 and clip.source_fps == pytest.approx(source.fps)
    duration = (source.num_frames - 1) / source.fps
    assert clip.num_frames == int(np.floor(duration * 30.0 + 1e-6)) + 1
    assert clip.theta.dtype == np.float32 and clip.theta.shape == (clip.num_frames, 58, 3)
    assert clip.coverage[0] and clip.coverage[1] and 18 <= clip.coverage.sum() <= 58
    expected = "mixamo" if rel.startswith("fbx/") else "bandai" if rel.startswith("bvh/bandai") else EXPECTED_MAP[rel[4:]]
    assert clip.joint_map == expected
    # ground-plane path starts at the origin, facing +Z
    assert np.abs(clip.root_translation[0, [0, 2]]).max() < 1e-6
    assert abs(clip.theta[0, 0, 1]) < 1e-4 and np.linalg.norm(clip.theta[:, 0, [0, 2]], axis=-1).max() < 1e-4


def test_unknown_skeleton_names_file_joints_and_fix(shared_motion: Path, body) -> None:  # type: ignore[no-untyped-def]
    path = shared_motion / "bvh" / "edge" / "sinusoidal.bvh"
    with pytest.raises(InputFileError) as err:
        transfer(load_motion(path), body)
    msg = str(err.value)
    assert str(path) in msg and "base, child1, child2, child3" in msg and "YAML" in msg and "--map" in msg


def test_corrupt_fbx_fails_cleanly(shared_motion: Path) -> None:
    with pytest.raises(InputFileError) as err:
        load_motion(shared_motion / "fbx" / "expected_failure" / "Samba_Dancing_corrupt.fbx")
    assert "Samba_Dancing_corrupt.fbx" in str(err.value)


def test_cmu_retarget_is_scaled_and_moves(shared_motion: Path, body) -> None:  # type: ignore[no-untyped-def]
    """01_01 (forward jumps, ~0.056 m units): the path is metres at template scale."""
    tr = transfer(load_motion(shared_motion / "bvh" / "cmu_mb" / "01_01.bvh"), body)
    assert 0.85 < tr.scale < 1.15
    path = np.linalg.norm(np.diff(tr.clip.root_translation[:, [0, 2]], axis=0), axis=-1).sum()
    assert 3.0 < path < 30.0
    assert tr.clip.meta["source_frames"] == 2752


@pytest.mark.parametrize("rel", ["bvh/cmu_max/131_03.bvh", "bvh/bandai/dataset-1_bow_normal_001.bvh",
                                 "fbx/mixamo_noskin/Walking.fbx"])  # fmt: skip
def test_bone_directions_independently(shared_motion: Path, body, rel: str) -> None:  # type: ignore[no-untyped-def]
    """Re-measure without the transfer's own data: the reader's FK of the 30 fps source
    against the template posed by mocagen.body.lbs.pose_body from the stored clip."""
    from mocagen.body.lbs import pose_body
    from mocagen.body.skeleton import JOINT_NAMES
    from mocagen.motion.kinematics import forward_kinematics as source_fk
    from mocagen.retarget.solve import yaw_matrix
    from mocagen.retarget.transfer import resample_source

    source = _load(shared_motion / rel)
    tr = transfer(source, body)
    rot, root, local_t = resample_source(source)
    _, P = source_fk(source.parents, rot, root, source.offsets, local_t)
    P = P @ yaw_matrix(np.array(-np.radians(tr.clip.meta["source_heading_deg"]))).T
    posed = pose_body(body, tr.clip.theta, None, tr.clip.root_translation).joints.astype(np.float64)
    bones = [(a, b) for a, b in tr.plan.bones if not JOINT_NAMES[a].endswith("_ankle")]
    d_t = np.stack([posed[:, b] - posed[:, a] for a, b in bones], 1)
    d_s = np.stack([P[:, tr.plan.t2s[b]] - P[:, tr.plan.t2s[a]] for a, b in bones], 1)
    cos = np.sum(d_t * d_s, -1) / (np.linalg.norm(d_t, axis=-1) * np.linalg.norm(d_s, axis=-1))
    ang = np.degrees(np.arccos(np.clip(cos, -1, 1)))
    assert len(bones) >= 12 and np.median(ang) < 1.0 and np.percentile(ang, 95) < 3.0
