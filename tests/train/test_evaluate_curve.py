"""Evaluation that says what was learned: the new metrics against hand-computed values,
evenly sampled --max-frames, the mean-pose baseline, step checkpoints with --keep, and
the learning-curve CSV/PNG."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
import torch
from click.testing import CliRunner
from train_fakes import train_one_thread

from mocagen.body.skeleton import JOINT_INDEX, JOINT_NAMES, SMPL24_INDEX
from mocagen.geometry.rotations import axis_angle_to_matrix
from mocagen.shards.reader import open_dataset
from mocagen.train.config import load_config

TINY = {
    "data.batch_size": 4, "data.input_res": 64, "data.render_res": 32, "data.correspondences": 32,
    "model.backbone": "tiny", "model.hidden": 64, "render.samples": 512, "render.radius": 1, "render.sigma": 0.5,
    "optim.lr_generator": 1e-3, "output.log_every": 1,
}  # fmt: skip


def _cfg(ds, tpl, out, steps, every, **extra):
    return load_config(None, {**TINY, "data.dataset": str(ds), "data.template": str(tpl), "optim.steps": steps,
                              "output.dir": str(out), "output.checkpoint_every": every, **extra})  # fmt: skip


@pytest.fixture(scope="module")
def run4(fake_dataset, template_file, tmp_path_factory):
    """4 steps, checkpoint every 2: ckpt-0, -2, -4."""
    out = tmp_path_factory.mktemp("run4")
    train_one_thread(_cfg(fake_dataset, template_file, out, 4, 2))
    return out


# ------------------------------------------------------------------ metrics by hand


def _rot(axis, deg):
    return axis_angle_to_matrix(np.asarray(axis, np.float64) / np.linalg.norm(axis) * np.radians(deg))


def _frames(template, rotmats, betas):
    """A batch of given local rotations (B, 58, 3, 3) and betas: targets from the same body model."""
    from mocagen.geometry.rotations import matrix_to_axis_angle
    from mocagen.train.body_torch import BodyModel
    from mocagen.train.losses import posed

    body = BodyModel(template)
    rot = torch.as_tensor(rotmats, dtype=torch.float32)
    beta = torch.as_tensor(betas, dtype=torch.float32)
    _, j = posed(body, rot, beta)
    pose = torch.as_tensor(matrix_to_axis_angle(np.asarray(rotmats, np.float64)), dtype=torch.float32)
    return body, {"rotmat": rot, "beta": beta, "joints3d": j, "pose": pose}


def _metrics(template, gt_rot, pred_rot, gt_beta, pred_beta):
    from mocagen.train.evaluate import _joint_sets, batch_metrics

    body, batch = _frames(template, gt_rot, gt_beta)
    pred = {"rotmat": torch.as_tensor(pred_rot, dtype=torch.float32),
            "beta": torch.as_tensor(pred_beta, dtype=torch.float32), "cam": torch.zeros(len(gt_rot), 3)}  # fmt: skip
    with torch.no_grad():
        sums = batch_metrics(pred, batch, body, None, _joint_sets(template))
    return {k: v / len(gt_rot) for k, v in sums.items()}


def _upright(B):
    r = np.tile(np.eye(3), (B, 58, 1, 1))
    r[:, 0] = np.diag([1.0, -1.0, -1.0])  # facing the camera
    return r


def test_joint_groups_partition_smpl24():
    from mocagen.train.evaluate import JOINT_GROUPS

    allpos = np.sort(np.concatenate(list(JOINT_GROUPS.values())))
    assert allpos.tolist() == list(range(24)) and all(len(v) == 8 for v in JOINT_GROUPS.values())


def test_elbow_30_deg_lands_in_body_joints_and_arms(synth_template):
    from train_fakes import rest_joints

    from mocagen.train.evaluate import body_joint_indices, finger_joint_indices

    assert len(body_joint_indices(synth_template)) == 23 and len(finger_joint_indices(synth_template)) == 28
    gt = _upright(2)
    pred = gt.copy()
    pred[:, JOINT_INDEX["left_elbow"]] = _rot([0, 0, 1], 30.0)
    m = _metrics(synth_template, gt, pred, np.zeros((2, 50)), np.zeros((2, 50)))
    assert m["root_orient_deg"] == pytest.approx(0.0, abs=1e-3)
    assert m["body23_rot_deg"] == pytest.approx(30.0 / 23, abs=1e-4)
    by_joint = dict(zip([synth_template.joint_names[j] for j in body_joint_indices(synth_template)], m["body23_by_joint"], strict=True))
    assert by_joint.pop("left_elbow") == pytest.approx(30.0, abs=1e-3)
    assert max(by_joint.values()) == pytest.approx(0.0, abs=1e-3)  # the other 22 body joints
    assert m["finger_rot_deg"] == pytest.approx(0.0, abs=1e-4)
    assert m["rot57_deg"] == pytest.approx(30.0 / 57, abs=1e-4)
    # wrist and hand swing about the elbow's z axis: chord 2 sin(15 deg) |offset|
    J = rest_joints()
    chord = [2 * np.sin(np.radians(15)) * np.linalg.norm(J[JOINT_INDEX[k]] - J[JOINT_INDEX["left_elbow"]])
             for k in ("left_wrist", "left_hand")]  # fmt: skip
    assert m["mpjpe_arms_mm"] == pytest.approx(sum(chord) / 8 * 1000, rel=1e-4)
    assert m["mpjpe_legs_mm"] == pytest.approx(0.0, abs=1e-3) and m["mpjpe_torso_mm"] == pytest.approx(0.0, abs=1e-3)
    assert m["mpjpe_mm"] == pytest.approx(sum(chord) / 24 * 1000, rel=1e-4)
    assert m["beta10_mse"] == 0.0 and m["beta50_mse"] == 0.0


def test_finger_root_and_beta_errors_by_hand(synth_template):
    gt = _upright(2)
    gt[1, JOINT_INDEX["left_knee"]] = _rot([1, 0, 0], 40.0)  # frame 1 differs; errors are relative
    pred = gt.copy()
    pred[:, JOINT_INDEX["left_index1"]] = gt[:, JOINT_INDEX["left_index1"]] @ _rot([0, 1, 0], 30.0)
    pred[:, JOINT_INDEX["right_thumb2"]] = _rot([1, 1, 0], 14.0)
    pred[0, 0] = gt[0, 0] @ _rot([0, 1, 0], 90.0)  # frame 0: root turned 90 deg, frame 1: 0
    gt_beta = np.zeros((2, 50))
    pred_beta = gt_beta.copy()
    pred_beta[0, 3] = 2.0  # in the first 10
    pred_beta[1, 20] = -1.0  # beyond
    m = _metrics(synth_template, gt, pred, gt_beta, pred_beta)
    assert m["root_orient_deg"] == pytest.approx(45.0, abs=1e-3)
    assert m["finger_rot_deg"] == pytest.approx((30.0 + 14.0) / 28, abs=1e-4)
    assert m["body23_rot_deg"] == pytest.approx(0.0, abs=1e-4)
    assert m["beta10_mse"] == pytest.approx((4.0 / 10 + 0.0) / 2)
    assert m["beta50_mse"] == pytest.approx((4.0 / 50 + 1.0 / 50) / 2)
    # a rigid turn of the whole body costs MPJPE but not PA-MPJPE
    turned = gt.copy()
    turned[0, 0] = pred[0, 0]
    m = _metrics(synth_template, gt, turned, gt_beta, gt_beta)
    assert m["root_orient_deg"] == pytest.approx(45.0, abs=1e-3) and m["rot57_deg"] == pytest.approx(0.0, abs=1e-4)
    assert m["mpjpe_mm"] > 50 and m["pa_mpjpe_mm"] < 0.05


def test_geodesic_exact_at_small_and_large_angles():
    from mocagen.train.evaluate import geodesic_deg

    a = _rot([0.3, -1, 2], 50.0)
    for deg in (1e-4, 0.5, 30.0, 179.9):
        assert geodesic_deg(a, a @ _rot([1, 2, 3], deg)) == pytest.approx(deg, rel=1e-6, abs=1e-9)


# ------------------------------------------------------------------ sampling, baseline


def test_max_frames_samples_evenly(run4, fake_dataset, template_file):
    from mocagen.train.evaluate import evaluate, evaluate_mean, sample_indices

    assert sample_indices(16, 5).tolist() == [0, 4, 8, 11, 15]
    assert sample_indices(16, 40).tolist() == list(range(16)) and sample_indices(1000, 1).tolist() == [0]
    res = evaluate(run4 / "ckpt-0000004.pt", str(fake_dataset), "test", max_frames=5)
    assert res["frames"] == 5 and res["frame_indices"] == [0, 4, 8, 11, 15] and res["split_frames"] == 16
    # which frames were evaluated, seen through the metrics: the mean pose's body-joint error is
    # the mean angle of the true rotations of exactly those frames (both test clips, not the first 5)
    cfg = _cfg(fake_dataset, template_file, run4, 1, 1)
    m = evaluate_mean(cfg, "test", max_frames=5)
    split = open_dataset(fake_dataset)["test"]
    ang = [np.degrees(np.linalg.norm(split.read(i, ["pose"])["pose"][SMPL24_INDEX[1:]], axis=-1)).mean() for i in range(16)]
    assert m["body23_rot_deg"] == pytest.approx(np.mean([ang[i] for i in (0, 4, 8, 11, 15)]), rel=1e-4)
    assert abs(m["body23_rot_deg"] - np.mean(ang[:5])) > 1e-3


def test_baseline_mean_on_dataset_matches_hand_values(fake_dataset, template_file, tmp_path):
    from mocagen.cli.evaluate import evaluate as cmd
    from mocagen.train.data import camera_pose
    from mocagen.train.evaluate import geodesic_deg

    out = tmp_path / "mean.json"
    args = ["--baseline", "mean", str(fake_dataset), "--split", "test", "--json", str(out), "--set",
            f"data.template={template_file}", "--set", "data.input_res=64", "--set", "data.render_res=32",
            "--per-joint"]  # fmt: skip
    res = CliRunner().invoke(cmd, args)
    assert res.exit_code == 0, res.output
    assert "mean pose" in res.output and "body23_rot_deg" in res.output
    m = json.loads(out.read_text())
    assert m["frames"] == 16 and m["checkpoint"] is None and m["baseline"] == "mean"
    split = open_dataset(fake_dataset)["test"]
    fr = [split.read(i, ["pose", "R", "shape"]) for i in range(len(split))]
    pose = np.stack([camera_pose(f["pose"], f["R"]) for f in fr])
    beta = np.stack([f["shape"] for f in fr]).astype(np.float64)
    # the 23 body joints are predicted as identity: the error is the angle |theta_j| of the truth
    want_joint = np.degrees(np.linalg.norm(pose[:, SMPL24_INDEX[1:]], axis=-1)).mean(0)  # (23,)
    want_body = want_joint.mean()
    by_joint = m["body23_rot_deg_by_joint"]
    assert list(by_joint) == [JOINT_NAMES[j] for j in SMPL24_INDEX[1:]]
    assert list(by_joint.values()) == pytest.approx(want_joint.tolist(), rel=1e-4, abs=1e-4)
    assert np.mean(list(by_joint.values())) == pytest.approx(m["body23_rot_deg"], rel=1e-6)
    assert max(want_joint) > 1.0  # the fake frames bend some body joints
    # --per-joint prints a row per joint, with the JSON's value
    row = next(r for r in res.output.splitlines() if r.startswith("left_knee_deg"))
    assert float(row.split()[1]) == pytest.approx(by_joint["left_knee"], abs=0.051)
    want_root = geodesic_deg(np.diag([1.0, -1.0, -1.0]), axis_angle_to_matrix(pose[:, 0])).mean()
    assert m["body23_rot_deg"] == pytest.approx(want_body, rel=1e-4)
    assert m["root_orient_deg"] == pytest.approx(want_root, rel=1e-4)
    assert m["beta10_mse"] == pytest.approx((beta[:, :10] ** 2).mean(), rel=1e-4)
    assert m["beta50_mse"] == pytest.approx((beta**2).mean(), rel=1e-4)
    assert 0.5 < m["fg_acc"] <= 1.0  # the true camera: the mean body overlaps the silhouette


def test_baseline_mean_of_run_dir_and_usage_errors(run4):
    from mocagen.cli.evaluate import evaluate as cmd

    res = CliRunner().invoke(cmd, ["--baseline", "mean", str(run4), "--max-frames", "3"])
    assert res.exit_code == 0, res.output
    m = json.loads((run4 / "metrics-mean-test.json").read_text())
    assert m["frames"] == 3 and m["frame_indices"] == [0, 8, 15]
    res = CliRunner().invoke(cmd, [str(run4)])
    assert res.exit_code != 0 and "is a directory" in res.output
    res = CliRunner().invoke(cmd, [str(run4 / "ckpt-last.pt"), "--set", "data.input_res=32"])
    assert res.exit_code != 0 and "--baseline mean only" in res.output
    res = CliRunner().invoke(cmd, [str(run4), "--curve", "--per-joint"])
    assert res.exit_code != 0 and "--per-joint applies to one checkpoint" in res.output


def test_flip_test_follows_the_checkpoint_and_the_flag(run4, fake_dataset, template_file, tmp_path):
    from mocagen.cli.evaluate import evaluate as cmd

    def metrics(ckpt, *flags):
        out = tmp_path / f"m{len(list(tmp_path.iterdir()))}.json"
        res = CliRunner().invoke(cmd, [str(ckpt), "--max-frames", "4", "--json", str(out), *flags])
        assert res.exit_code == 0, res.output
        return json.loads(out.read_text()), res.output

    plain, _ = metrics(run4 / "ckpt-last.pt")
    flipped, text = metrics(run4 / "ckpt-last.pt", "--flip-test")
    assert plain["flip_test"] is False and flipped["flip_test"] is True and "flip test" in text
    assert abs(plain["mpjpe_mm"] - flipped["mpjpe_mm"]) > 0.01  # a second, mirrored forward pass was averaged in
    on = tmp_path / "on"
    train_one_thread(_cfg(fake_dataset, template_file, on, 1, 1, **{"model.flip_test": True}))
    assert metrics(on / "ckpt-last.pt")[0]["flip_test"] is True
    assert metrics(on / "ckpt-last.pt", "--no-flip-test")[0]["flip_test"] is False
    res = CliRunner().invoke(cmd, ["--baseline", "mean", str(run4), "--flip-test"])
    assert res.exit_code != 0 and "--flip-test applies to a checkpoint" in res.output


# ------------------------------------------------------------------ checkpoints, curve


def test_step0_checkpoint_and_keep(fake_dataset, template_file, tmp_path):
    from mocagen.train.trainer import load_checkpoint, step_checkpoints

    ckpt = train_one_thread(_cfg(fake_dataset, template_file, tmp_path, 7, 2, **{"output.keep": 2}))
    assert [s for s, _ in step_checkpoints(tmp_path)] == [0, 6, 7]  # 2 and 4 pruned, step 0 kept, final step
    s0, s7 = (load_checkpoint(tmp_path / f"ckpt-000000{s}.pt") for s in (0, 7))
    assert s0["step"] == 0 and s7["step"] == 7 and "opt_g" not in s0
    assert load_checkpoint(ckpt)["step"] == 7 and "opt_g" in load_checkpoint(ckpt)
    w = "regressor.dec.weight"
    assert not torch.equal(s0["model"][w], s7["model"][w])
    # step 0 is the untrained model: a fresh model from the same seed
    from mocagen.train.model import DenseRaC

    torch.manual_seed(0)
    fresh = DenseRaC("tiny", 3, 64).state_dict()
    assert torch.equal(fresh[w], s0["model"][w])
    assert not list(tmp_path.glob("*.incomplete")) and not list(tmp_path.glob(".*incomplete"))


def test_cli_train_keep_zero(fake_dataset, template_file, tmp_path):
    import yaml

    from mocagen.cli.train import train as cmd

    cfg: dict = {}
    for k, v in {**TINY, "data.dataset": str(fake_dataset), "data.template": str(template_file),
                 "optim.steps": 4, "output.dir": str(tmp_path / "run"), "output.checkpoint_every": 2}.items():  # fmt: skip
        sec, key = k.split(".")
        cfg.setdefault(sec, {})[key] = v
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(cfg))
    res = CliRunner().invoke(cmd, [str(tmp_path / "c.yaml"), "--keep", "0", "--no-progress"])
    assert res.exit_code == 0, res.output
    names = sorted(p.name for p in (tmp_path / "run").glob("ckpt-*.pt"))
    assert names == ["ckpt-0000000.pt", "ckpt-last.pt"]
    assert json.loads((tmp_path / "run" / "config.json").read_text())["output"]["keep"] == 0
    res = CliRunner().invoke(cmd, [str(tmp_path / "c.yaml"), "--keep", "-1"])
    assert res.exit_code != 0


def test_curve_csv_png_and_losses_png(run4, fake_dataset):
    from mocagen.cli.evaluate import evaluate as cmd
    from mocagen.train.evaluate import evaluate

    res = CliRunner().invoke(cmd, [str(run4), "--curve", "--max-frames", "4", "--baseline", "mean"])
    assert res.exit_code == 0, res.output
    rows = list(csv.DictReader(open(run4 / "curve-test.csv")))
    assert [int(r["step"]) for r in rows] == [0, 2, 4] and all(int(r["frames"]) == 4 for r in rows)
    one = evaluate(run4 / "ckpt-0000002.pt", max_frames=4)
    assert float(rows[1]["mpjpe_mm"]) == pytest.approx(one["mpjpe_mm"], rel=1e-6)
    assert float(rows[1]["body23_rot_deg"]) == pytest.approx(one["body23_rot_deg"], rel=1e-6)
    doc = json.loads((run4 / "curve-test.json").read_text())
    assert doc["baseline"]["baseline"] == "mean" and len(doc["checkpoints"]) == 3
    import matplotlib.image

    for name in ("curve-test.png", "losses.png"):
        img = matplotlib.image.imread(run4 / name)
        assert img.shape[0] > 300 and img.shape[1] > 500, name
        assert img[..., :3].std() > 0.05, name  # something drawn, not a blank canvas
    assert "step 4" in res.output and "mean pose" in res.output
    # on other data: files of their own, the run's curve kept
    import shutil

    other = run4.parent / "other-data"
    shutil.copytree(fake_dataset, other)
    (other / "manifest.json").write_text(json.dumps({**json.loads((other / "manifest.json").read_text()), "plan_hash": "9f" * 32}))
    res = CliRunner().invoke(cmd, [str(run4), str(other), "--curve", "--max-frames", "2"])
    assert res.exit_code == 0, res.output
    assert all(int(r["frames"]) == 2 for r in csv.DictReader(open(run4 / "curve-test-on-other-data-9f9f9f9f.csv")))
    assert all(int(r["frames"]) == 4 for r in csv.DictReader(open(run4 / "curve-test.csv")))
