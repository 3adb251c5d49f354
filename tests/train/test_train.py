"""Training proof on tiny fake shards: a few hundred CPU steps lower the total loss by at
least 30%, every term stays finite, evaluate runs on the checkpoint, resume continues."""

from __future__ import annotations

import csv
import json
import math
import os
import re
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner
from train_fakes import train_one_thread

from mocagen.errors import InputFileError, RecipeError
from mocagen.train.config import load_config

STEPS = 200


def _overrides(ds, tpl, out, steps):
    return {
        "data.dataset": str(ds), "data.template": str(tpl), "data.batch_size": 8, "data.input_res": 64,
        "data.render_res": 32, "data.correspondences": 64, "model.backbone": "tiny", "model.hidden": 256,
        "render.samples": 2048, "render.radius": 1, "render.sigma": 0.5, "optim.lr_generator": 1e-3, "optim.lr_discriminator": 1e-3,
        "optim.steps": steps, "output.dir": str(out), "output.log_every": 1, "output.checkpoint_every": 100,
    }  # fmt: skip


@pytest.fixture(scope="module")
def trained(fake_dataset, template_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    return train_one_thread(load_config(None, _overrides(fake_dataset, template_file, out, STEPS))), out


def test_total_loss_drops_30_percent_all_terms_finite(trained):
    _, out = trained
    rows = list(csv.DictReader(open(out / "losses.csv")))
    assert len(rows) == STEPS
    terms = ["rpj", "msk", "adv", "rec", "rgr", "total", "disc"]
    vals = np.array([[float(r[t]) for t in terms] for r in rows])
    assert np.isfinite(vals).all()
    total = vals[:, terms.index("total")]
    first, last = total[:10].mean(), total[-20:].mean()
    assert last <= 0.7 * first, (first, last)
    # the supervised terms learn too
    for t in ("rpj", "rec", "rgr"):
        col = vals[:, terms.index(t)]
        assert col[-20:].mean() < col[:10].mean(), t
    assert json.loads((out / "config.json").read_text())["model"]["backbone"] == "tiny"


def test_evaluate_on_checkpoint(trained, fake_dataset):
    from mocagen.cli.evaluate import evaluate as cmd

    ckpt, out = trained
    res = CliRunner().invoke(cmd, [str(ckpt), str(fake_dataset), "--split", "test"])
    assert res.exit_code == 0, res.output
    assert "mpjpe_mm" in res.output and "coarse14_f1" in res.output
    m = json.loads((ckpt.parent / "metrics-test.json").read_text())
    assert m["frames"] == 16
    for k in ("mpjpe_mm", "pa_mpjpe_mm", "mpvpe_mm"):
        assert 1.0 < m[k] < 1000.0, (k, m[k])
    assert m["pa_mpjpe_mm"] <= m["mpjpe_mm"]
    assert math.isfinite(m["mse_theta_beta"]) and m["mse_theta_beta"] > 0
    assert 0.5 < m["fg_acc"] <= 1.0 and 0.0 < m["fg_f1"] <= 1.0
    assert 0.0 < m["coarse14_f1"] <= 1.0 and 0.0 < m["up6_acc"] <= 1.0
    assert m["dataset"] == m["trained_on"] == str(fake_dataset)


def test_evaluate_on_other_data_keeps_the_runs_own_metrics(trained, fake_dataset, tmp_path):
    import shutil

    from mocagen.cli.evaluate import evaluate as cmd

    ckpt, out = trained
    other = tmp_path / "held-out"
    shutil.copytree(fake_dataset, other)
    manifest = json.loads((other / "manifest.json").read_text())
    manifest["plan_hash"] = "ab12cd34" * 8  # a plan of its own, as another build has
    (other / "manifest.json").write_text(json.dumps(manifest))
    own = ckpt.parent / "metrics-test.json"
    assert CliRunner().invoke(cmd, [str(ckpt), str(fake_dataset) + "/", "--max-frames", "5"]).exit_code == 0
    assert json.loads(own.read_text())["frames"] == 5
    res = CliRunner().invoke(cmd, [str(ckpt), str(other) + "/", "--max-frames", "3"])
    assert res.exit_code == 0, res.output
    theirs = json.loads((ckpt.parent / "metrics-test-on-held-out-ab12cd34.json").read_text())
    assert theirs["frames"] == 3 and theirs["dataset"] == str(other) + "/" and theirs["trained_on"] == str(fake_dataset)
    assert json.loads(own.read_text())["frames"] == 5  # not overwritten
    res = CliRunner().invoke(cmd, ["--baseline", "mean", str(out), str(other), "--max-frames", "2"])
    assert res.exit_code == 0, res.output
    mean = json.loads((out / "metrics-mean-test-on-held-out-ab12cd34.json").read_text())
    assert mean["frames"] == 2 and mean["dataset"] == str(other) and mean["trained_on"] == str(fake_dataset)


def test_second_pose_reader_learns_and_each_reader_evaluates(fake_dataset, template_file, tmp_path):
    """model.pose_reader stats with two MLPs (model.stats_readers 2): the reader of the part
    statistics learns the training frames' rotations, and one checkpoint evaluates with stats and
    with mean (same weights)."""
    import torch

    from mocagen.train.evaluate import evaluate
    from mocagen.train.trainer import load_checkpoint

    over = {**_overrides(fake_dataset, template_file, tmp_path / "run", STEPS), "model.part_stats": True,
            "model.encoding": "onehot", "model.pose_reader": "stats", "model.stats_readers": 2}  # fmt: skip
    ckpt = train_one_thread(load_config(None, over))
    start = evaluate(tmp_path / "run" / "ckpt-0000000.pt", split="train", flip_test=False)
    end = evaluate(ckpt, split="train", flip_test=False)  # body rotations from the second reader alone
    assert end["body23_rot_deg"] < 0.6 * start["body23_rot_deg"], (start["body23_rot_deg"], end["body23_rot_deg"])
    state = load_checkpoint(ckpt)
    cfg = json.loads(state["config_json"])
    cfg["model"]["pose_reader"] = "mean"
    state["config_json"] = json.dumps(cfg)
    torch.save(state, tmp_path / "mean.pt")
    both = evaluate(tmp_path / "mean.pt", split="train", flip_test=False)
    assert both["body23_rot_deg"] != end["body23_rot_deg"] and both["root_orient_deg"] == pytest.approx(end["root_orient_deg"])
    # --pose-reader picks the reader of the same weights without touching the checkpoint
    as_mean = evaluate(ckpt, split="train", flip_test=False, pose_reader="mean")
    assert as_mean["body23_rot_deg"] == pytest.approx(both["body23_rot_deg"]) and as_mean["pose_reader"] == "mean"
    alone = evaluate(ckpt, split="train", flip_test=False, pose_reader="regressor")
    assert alone["body23_rot_deg"] not in (pytest.approx(end["body23_rot_deg"]), pytest.approx(both["body23_rot_deg"]))
    assert alone["root_orient_deg"] == pytest.approx(end["root_orient_deg"]) and end["pose_reader"] == "stats"
    from mocagen.cli.evaluate import evaluate as cmd

    res = CliRunner().invoke(cmd, [str(ckpt), "--split", "train", "--no-flip-test", "--pose-reader", "regressor"])
    assert res.exit_code == 0, res.output
    written = json.loads((tmp_path / "run" / "metrics-train-regressor.json").read_text())
    assert written["pose_reader"] == "regressor" and written["body23_rot_deg"] == pytest.approx(alone["body23_rot_deg"])
    plain = train_one_thread(load_config(None, {**_overrides(fake_dataset, template_file, tmp_path / "plain", 0),
                                                "model.part_stats": True, "model.encoding": "onehot"}))  # fmt: skip
    with pytest.raises(RecipeError) as info:
        evaluate(plain, split="train", pose_reader="stats")
    assert str(info.value) == (f"{plain}: --pose-reader stats: the checkpoint has no second pose reader (it was "
                               "trained with model.pose_reader: regressor)")  # fmt: skip
    # predict --pose-reader: the same choice on a frame exported as DensePose writes it
    import cv2

    from mocagen.cli.predict import predict
    from mocagen.shards.reader import open_dataset

    png = tmp_path / "f_IUV.png"
    cv2.imwrite(str(png), open_dataset(fake_dataset)["train"].read(0, ["iuv"])["iuv"])  # array channel 0 = I
    poses = {}
    for reader in ("regressor", "stats"):
        res = CliRunner().invoke(predict, [str(ckpt), str(png), "--out", str(tmp_path / reader), "--refine", "0",
                                           "--pose-reader", reader, "--json"])  # fmt: skip
        assert res.exit_code == 0, res.output
        (rec,) = [json.loads(line) for line in res.stdout.splitlines()]
        assert rec["pose_reader"] == reader
        poses[reader] = np.asarray(rec["pose"])
    assert poses["regressor"].shape == (58, 3) and np.allclose(poses["regressor"][0], poses["stats"][0])
    assert np.abs(poses["regressor"][1:] - poses["stats"][1:]).max() > 1e-3
    proc = subprocess.run([sys.executable, "-m", "mocagen", "predict", str(plain), str(png), "--out", str(tmp_path / "p"),
                           "--pose-reader", "mean"], capture_output=True, text=True)  # fmt: skip
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert f"{plain}: --pose-reader mean: the checkpoint has no second pose reader" in proc.stderr
    assert not (tmp_path / "p").exists()


def test_dataset_tag_names_other_data_by_folder_and_plan(tmp_path, monkeypatch):
    from mocagen.train.evaluate import dataset_tag

    for name, plan in (("a", "11" * 32), ("b/eval", "11" * 32), ("c/eval", "22" * 32), ("bare", None)):
        (tmp_path / name).mkdir(parents=True)
        (tmp_path / name / "manifest.json").write_text(json.dumps({"plan_hash": plan} if plan else {}))
    monkeypatch.chdir(tmp_path)
    assert dataset_tag(None, "a") == ""
    assert dataset_tag(str(tmp_path / "b" / "eval"), "a") == ""  # the same plan, elsewhere
    assert dataset_tag("c/eval", "a") == "-on-eval-22222222" != dataset_tag("x/eval", "a")  # same name, other plan
    assert dataset_tag("bare/", str(tmp_path / "bare")) == ""  # no plan hash: the same folder
    assert dataset_tag("bare", "a") == "-on-bare"
    assert dataset_tag("a", "gone") == "-on-a-11111111"  # the training data is no longer there


def test_resume_continues_from_checkpoint(fake_dataset, template_file, tmp_path):
    from mocagen.train.trainer import load_checkpoint, train

    o = _overrides(fake_dataset, template_file, tmp_path, 6)
    o["output.checkpoint_every"] = 3
    train(load_config(None, o))
    o["optim.steps"] = 9
    ckpt = train(load_config(None, o), resume=True)
    state = load_checkpoint(ckpt)
    assert state["step"] == 9
    rows = list(csv.DictReader(open(tmp_path / "losses.csv")))
    assert [int(r["step"]) for r in rows] == list(range(1, 10))
    from mocagen.train.trainer import step_checkpoints

    assert [s for s, _ in step_checkpoints(tmp_path)] == [0, 3, 6, 9]  # the resumed run keeps the first's
    # resuming with another model or other losses: one line naming the checkpoint and the key, nothing written
    before = (tmp_path / "losses.csv").read_bytes()
    o["optim.steps"] = 12
    for key, value, says in (("model.part_stats", True, "model.part_stats: False -> True"), ("loss.rpj", 7.0, "loss.rpj: ")):
        with pytest.raises(RecipeError, match=rf"ckpt-last.pt: --resume with a config that changes what the run learns "
                                              rf"\({re.escape(says)}"):  # fmt: skip
            train(load_config(None, {**o, key: value}), resume=True)
    assert (tmp_path / "losses.csv").read_bytes() == before
    # training into it again without --resume would overwrite its history: refused
    with pytest.raises(RecipeError, match=r"output.dir holds a run already \(ckpt-last.pt\); --resume to continue it"):
        train(load_config(None, o))
    assert (tmp_path / "losses.csv").read_bytes() == before
    # a run killed after logging steps 10, 11 and half a row, before its next checkpoint (step 9)
    with open(tmp_path / "losses.csv", "a") as fh:
        fh.write(before.decode().splitlines()[-1].replace("9,", "10,", 1) + "\n")
        fh.write(before.decode().splitlines()[-1].replace("9,", "11,", 1) + "\n")
        fh.write("12,0,0.")
    train(load_config(None, o), resume=True)
    rows = list(csv.DictReader(open(tmp_path / "losses.csv")))
    assert [int(r["step"]) for r in rows] == list(range(1, 13))  # one row a step
    # a FIFO where the checkpoint was: refused before it is opened, not a wait for a writer
    (tmp_path / "ckpt-last.pt").unlink()
    os.mkfifo(tmp_path / "ckpt-last.pt")
    with pytest.raises(RecipeError) as info:
        train(load_config(None, {**o, "optim.steps": 15}), resume=True)
    assert str(info.value) == (f"{tmp_path / 'ckpt-last.pt'}: output.dir: expected a file (train writes it), found a "
                               "FIFO (named pipe); move it away, or train into a new output.dir")  # fmt: skip
    with pytest.raises(InputFileError) as info2:  # every reader of a checkpoint refuses it before opening it
        load_checkpoint(tmp_path / "ckpt-last.pt")
    assert str(info2.value) == (f"{tmp_path / 'ckpt-last.pt'}: expected a checkpoint written by 'mocagen train', "
                                "found a FIFO (named pipe)")  # fmt: skip


def test_resume_reads_keys_an_older_trainer_lacked_as_their_defaults():
    from mocagen.train.trainer import config_change

    now = json.loads(json.dumps(load_config(None, {"model.part_stats": True}).to_dict()))  # as train compares them
    older = json.loads(json.dumps(now))
    del older["model"]["stats_fit"]  # a checkpoint written before the key existed
    assert config_change(older, now) is None
    quadratic = json.loads(json.dumps(load_config(None, {"model.part_stats": True, "model.stats_fit": "quadratic"}).to_dict()))
    assert config_change(older, quadratic) == "model.stats_fit: 'affine' -> 'quadratic'"
    assert config_change(now, {**now, "model": {**now["model"], "hidden": 64}}) == "model.hidden: 1024 -> 64"


def test_config_errors_name_key_and_near_miss(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("optim:\n  lr_generatr: 0.001\n")
    with pytest.raises(RecipeError, match=r"c.yaml: unknown key 'optim.lr_generatr'; did you mean 'optim.lr_generator'"):
        load_config(p)
    p.write_text("data:\n  batch_size: many\n")
    with pytest.raises(RecipeError, match=r"c.yaml: data.batch_size: expected an int, found 'many'"):
        load_config(p)
    p.write_text("loss:\n  msk: 0\n  adv: 1\n")
    cfg = load_config(p)
    assert cfg.loss.msk == 0.0 and not cfg.loss.enabled("msk") and cfg.loss.adv == 1.0
    # --set values are read as a recipe's are: one line naming the config and the key, no run directory
    for item, says in (("optim.seed=[1,", "--set optim.seed: value '[1,' at 1:4 is not valid YAML"),
                       ("optimseed", "--set 'optimseed': expected KEY=VALUE"),
                       ("data={a: 1, a: 2}", "--set data: value '{a: 1, a: 2}' names key 'a' twice")):  # fmt: skip
        r = subprocess.run([sys.executable, "-m", "mocagen", "train", str(p), "--set", item, "--set",
                            f"output.dir={tmp_path / 'run'}"], capture_output=True, text=True)  # fmt: skip
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2 and len(lines) == 1 and lines[0].startswith(f"error: {p}: {says}"), r.stderr
    assert not (tmp_path / "run").exists()
    # a bad value given with --set is named as --set's; the file's own faults stay the file's
    p.write_text("optim:\n  steps: 2\n")
    for key, value, says in (("data.batch_size", -5, "data.batch_size: expected an int in 1..65536, found -5"),
                             ("optim.lr_generatr", 1, "unknown key 'optim.lr_generatr'; did you mean 'optim.lr_generator'"),
                             ("augment.densepose", 7, "augment.densepose: expected true, false or a probability")):  # fmt: skip
        with pytest.raises(RecipeError) as info:
            load_config(p, {key: value})
        assert str(info.value).startswith(f"{p}: --set {says}"), str(info.value)
    p.write_text("data:\n  batch_size: 0\n")
    with pytest.raises(RecipeError) as info:
        load_config(p, {"data.workers": -1})
    assert str(info.value) == f"{p}: data.batch_size: expected an int in 1..65536, found 0"
    assert load_config(p, {"data.batch_size": 4}).data.batch_size == 4  # --set may mend the file's value


def test_cli_train_progress_and_ablation(fake_dataset, template_file, tmp_path):
    import yaml

    from mocagen.cli.train import train as cmd

    o = _overrides(fake_dataset, template_file, tmp_path / "run", 3)
    cfg: dict = {}
    for k, v in o.items():
        sec, key = k.split(".")
        cfg.setdefault(sec, {})[key] = v
    p = tmp_path / "cfg.yaml"
    p.write_text(yaml.safe_dump(cfg))
    res = CliRunner().invoke(cmd, [str(p), "--set", "optim.steps=2"])
    assert res.exit_code == 0, res.output
    assert "checkpoint:" in res.output and len((tmp_path / "run" / "losses.csv").read_text().splitlines()) == 3
    res = CliRunner().invoke(cmd, [str(p), "--set", "optim.steps=2", "--ablation", str(tmp_path / "abl")])
    assert res.exit_code == 0, res.output
    header = next(line for line in res.output.splitlines() if line.startswith("metric "))
    assert all(v in header for v in ("full", "-rpj", "-msk", "-adv", "supervised", "-rec-rgr")), res.output
    results = json.loads((tmp_path / "abl" / "ablation.json").read_text())
    assert len(results) == 7 and all(r["frames"] == 16 for r in results.values())
    assert results["mean pose"]["frames"] == 16 and "supervised" in results
    assert "msk" not in (tmp_path / "abl" / "no_msk" / "losses.csv").read_text().splitlines()[0]


def test_bench_train_reports_shares(template):  # noqa: ARG001 - needs the cached real template
    from mocagen.bench.train import run_bench

    r = run_bench("tiny", batch=2, res=64, render_res=16, repeat=1, device="cpu")
    # what the benchmark reports, not how fast this machine is (timings are benchmarks' business)
    assert r["batch"] == 2 and r["forward_ms"] > 0 and r["forward_backward_ms"] > 0
    assert np.isfinite(r["render_and_compare_share"]) and r["render_and_compare_share"] > 0.0


def test_exponent_numbers_yaml_reads_as_strings_are_numbers(tmp_path):
    """PyYAML reads 1e-3 as the string '1e-3'; a float key takes it, a non-number still fails."""
    import yaml

    assert yaml.safe_load("lr: 1e-3")["lr"] == "1e-3"
    cfg = load_config(None, {"optim.lr_generator": "1e-3", "optim.lr_discriminator": "2.5E-4"})
    assert cfg.optim.lr_generator == 0.001 and cfg.optim.lr_discriminator == 0.00025
    p = tmp_path / "t.yaml"
    p.write_text("optim:\n  lr_generator: 3e-5\n")
    assert load_config(p).optim.lr_generator == 3e-5
    for bad in ("1e999", "fast", "1e-3x"):
        with pytest.raises(RecipeError, match=rf"optim.lr_generator: expected a number, found '{bad}'"):
            load_config(None, {"optim.lr_generator": bad})


def test_train_refuses_shards_of_another_or_mixed_atlas_versions(fake_dataset, template_file, tmp_path, rerecord_shards):
    """U, V of two chart layouts never meet in one run: one line naming a shard of each."""
    import shutil

    import h5py

    from mocagen.errors import ShardError
    from mocagen.train.trainer import train

    ds = tmp_path / "ds"
    shutil.copytree(fake_dataset, ds)
    shards = sorted((ds / "shards").glob("train-*.h5"))
    with h5py.File(shards[0], "r+") as f:
        del f.attrs["atlas_version"]  # a shard of atlas version 1
    rerecord_shards(ds)
    o = _overrides(ds, template_file, tmp_path / "run", 2)
    with pytest.raises(ShardError, match=r"expected shards of one atlas version .* found 1 \(.*train-00000.h5\), 2 \("):
        train(load_config(None, o))
    for s in shards[1:]:
        with h5py.File(s, "r+") as f:
            del f.attrs["atlas_version"]
    rerecord_shards(ds)
    with pytest.raises(ShardError, match=r"train-00000.h5: atlas_version 1, the template loaded .* has atlas version 2"):
        train(load_config(None, o))
    assert not (tmp_path / "run" / "losses.csv").exists()


def test_a_bad_device_or_a_damaged_run_config_is_one_line(fake_dataset, template_file, tmp_path):
    import torch

    from mocagen.errors import InputFileError
    from mocagen.train.evaluate import config_from_json, trained_dataset
    from mocagen.train.trainer import pick_device, train

    with pytest.raises(RecipeError, match=r"device: expected auto, cpu, cuda, cuda:N or mps, found 'gpu9'"):
        pick_device("gpu9")
    if not torch.cuda.is_available():
        with pytest.raises(RecipeError, match=r"device: 'cuda', but this torch sees no CUDA GPU"):
            pick_device("cuda")
    o = _overrides(fake_dataset, template_file, tmp_path / "run", 2)
    with pytest.raises(RecipeError, match="device: expected auto"):
        train(load_config(None, {**o, "device": "gpu9"}))
    assert not (tmp_path / "run").exists()  # checked before the run directory is made
    for text, says in (('{"data": 5', r"run/config.json:1:11: expected the run's resolved config as JSON"),
                       ("[1]", r"run/config.json: expected a JSON object of config sections, found list"),
                       ('{"data": 5}', r"run/config.json:data: expected a section \(a JSON object of keys\), found 5")):  # fmt: skip
        for read in (trained_dataset, config_from_json):
            with pytest.raises(InputFileError, match=says):
                read(text, source="run/config.json")  # type: ignore[operator]
