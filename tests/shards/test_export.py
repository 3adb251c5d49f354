"""mocagen export spin: SPIN-style npz and DensePose-convention IUV PNGs."""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "train"))
from train_fakes import synthetic_template, write_fake_dataset  # noqa: E402

from mocagen.body.skeleton import SMPL24_INDEX  # noqa: E402
from mocagen.geometry.rotations import axis_angle_to_matrix  # noqa: E402
from mocagen.shards import open_dataset  # noqa: E402
from mocagen.shards.export import SMPL24_PARENTS, export_spin, global_rotations  # noqa: E402


@pytest.fixture(scope="module")
def ds_root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("ds_export")
    return write_fake_dataset(root, synthetic_template(nseg=8, nring=4), {"train": 1, "test": 2}, frames=4, size=48)


def test_spin_npz_fields_and_pngs(ds_root, tmp_path):
    path = export_spin(ds_root, tmp_path, "test")
    npz = np.load(path)
    n = 8
    shapes = {"center": (n, 2), "scale": (n,), "part": (n, 24, 3), "S": (n, 24, 4), "pose": (n, 72),
              "shape": (n, 10), "has_smpl": (n,), "pose58": (n, 58, 3), "shape50": (n, 50), "imgname": (n,)}  # fmt: skip
    for k, want in shapes.items():
        assert npz[k].shape == want, k
    assert (npz["has_smpl"] == 0).all() and set(npz["gender"]) == {"n"}
    test = open_dataset(ds_root)["test"]
    for i in (0, 5):
        frame = test[i]
        png = cv2.imread(str(tmp_path / npz["imgname"][i]), cv2.IMREAD_UNCHANGED)
        np.testing.assert_array_equal(png, frame["iuv"])  # array channel 0 = I, as DensePose writes
        np.testing.assert_allclose(npz["part"][i, :, :2], frame["joints2d"][SMPL24_INDEX], atol=1e-4)
        j3 = frame["joints3d_cam"][SMPL24_INDEX] - frame["joints3d_cam"][1]
        np.testing.assert_allclose(npz["S"][i, :, :3], j3, atol=1e-5)
        ys, xs = np.nonzero(frame["iuv"][..., 0])
        side = max(xs.max() - xs.min() + 1, ys.max() - ys.min() + 1)
        assert npz["scale"][i] == pytest.approx(1.2 * side / 200, rel=1e-5)
        assert npz["center"][i] == pytest.approx([(xs.min() + xs.max()) / 2, (ys.min() + ys.max()) / 2])
    assert np.abs(npz["S"][:, 0, :3]).max() < 1e-6  # SMPL joint 0 is the pelvis: root-centred


def test_a_second_export_into_the_same_folder_leaves_only_its_own_frames(ds_root, tmp_path):
    export_spin(ds_root, tmp_path, "test")
    assert len(list((tmp_path / "iuv" / "test").glob("*.png"))) == 8
    (tmp_path / "iuv" / "test" / "notes.png").write_bytes(b"x")  # not an exported frame: kept
    npz = np.load(export_spin(ds_root, tmp_path, "test", limit=3))
    left = sorted(q.name for q in (tmp_path / "iuv" / "test").glob("*.png"))
    assert left == sorted([Path(n).name for n in npz["imgname"]] + ["notes.png"]) and len(npz["imgname"]) == 3


def test_smpl24_pose_recomposes_global_rotations(ds_root, tmp_path):
    npz = np.load(export_spin(ds_root, tmp_path, "test"))
    local = axis_angle_to_matrix(npz["pose"].reshape(-1, 24, 3).astype(np.float64))
    G = np.empty_like(local)
    for k, p in enumerate(SMPL24_PARENTS):
        G[:, k] = local[:, k] if p < 0 else G[:, p] @ local[:, k]
    ours = global_rotations(npz["pose58"].astype(np.float64))[:, SMPL24_INDEX]
    assert np.abs(G - ours).max() < 1e-4


def test_cli_export_limit(ds_root, tmp_path):
    from mocagen.cli.export import export

    res = CliRunner().invoke(export, ["spin", str(ds_root), "--split", "train", "--dest", str(tmp_path), "--limit", "3"])
    assert res.exit_code == 0, res.output
    npz = np.load(tmp_path / "train.npz")
    assert len(npz["imgname"]) == 3 and len(list((tmp_path / "iuv" / "train").glob("*.png"))) == 3
