"""What ``predict`` and ``evaluate`` refuse in one line before writing anything: damaged
checkpoints, checkpoints of another template, two inputs of one output NAME; and image ids
that would name files outside --out."""

from __future__ import annotations

import base64
import json
import subprocess
import sys

import cv2
import numpy as np
import pytest
import torch
from train_fakes import train_tiny

from mocagen.errors import InputFileError, MocagenError, RecipeError


@pytest.fixture(scope="module")
def ckpt(fake_dataset, template_file, tmp_path_factory):
    return train_tiny(fake_dataset, template_file, tmp_path_factory.mktemp("refusal_run"), {
        "data.batch_size": 8, "data.correspondences": 64, "model.hidden": 64, "render.samples": 512, "optim.steps": 0,
        "device": "cpu",
    })  # fmt: skip


def _person_iuv(h=40, w=30):
    iuv = np.zeros((h, w, 3), np.uint8)
    iuv[5 : h - 5, 8 : w - 8] = (2, 120, 60)
    iuv[5:12, 10 : w - 10, 0] = 23
    return iuv


def _predict(ckpt, *args):
    return subprocess.run([sys.executable, "-m", "mocagen", "predict", str(ckpt), *map(str, args), "--refine", "0",
                           "--min-pixels", "10"], capture_output=True, text=True)  # fmt: skip


def _damaged(ckpt, tmp_path, how):
    state = torch.load(ckpt, weights_only=True)
    first = next(iter(state["model"]))
    if how == "no model":
        del state["model"]
    elif how == "no config_json":
        del state["config_json"]
    elif how == "config not json":
        state["config_json"] = "{data: 1"
    elif how == "model not a dict":
        state["model"] = 5
    elif how == "wrong shape":
        state["model"][first] = torch.zeros(3)
    elif how == "nan weights":
        state["model"][first] = state["model"][first].clone().fill_(float("nan"))
    elif how == "input_res -5":
        cfg = json.loads(state["config_json"])
        cfg["data"]["input_res"] = -5
        state["config_json"] = json.dumps(cfg)
    path = tmp_path / "bad.pt"
    torch.save(state, path)
    return path, first


DAMAGE = {
    "no model": (InputFileError, "{p}: expected a checkpoint with keys model, config_json, found no 'model' (keys: "),
    "no config_json": (InputFileError, "{p}: expected a checkpoint with keys model, config_json, found no 'config_json'"),
    "config not json": (InputFileError, "{p}:config_json: expected the run's config as JSON, found text that is not JSON"),
    "model not a dict": (InputFileError, "{p}:model: expected a state dict (parameter name -> tensor), found int"),
    "wrong shape": (InputFileError, "{p}:model: expected the weights of the model its config_json describes, found "
                    "tensors: 1 of another shape, 0 missing, 0 unexpected (first: '{first}' of shape [3] for ["),
    "nan weights": (InputFileError, "{p}:model.{first}: expected finite weights, found "),
    "input_res -5": (RecipeError, "{p}: data.input_res: expected an int in 16..4096, found -5"),
}  # fmt: skip


@pytest.mark.parametrize("how", list(DAMAGE))
def test_damaged_checkpoint_is_one_error_naming_it_for_predict_and_evaluate(ckpt, fake_dataset, tmp_path, how):
    from mocagen.train.evaluate import evaluate
    from mocagen.train.predict import load_predictor

    path, first = _damaged(ckpt, tmp_path, how)
    cls, start = DAMAGE[how]
    start = start.format(p=path, first=first)
    for call in (lambda: load_predictor(path), lambda: evaluate(path, str(fake_dataset), max_frames=2)):
        with pytest.raises(MocagenError) as info:
            call()
        assert type(info.value) is cls and info.value.exit_code == 2
        assert str(info.value).startswith(start) and "\n" not in str(info.value), str(info.value)


@pytest.mark.parametrize("how", ["nan weights", "wrong shape"])
def test_damaged_checkpoint_cli_exit_2_one_line(ckpt, fake_dataset, tmp_path, how):
    path, _ = _damaged(ckpt, tmp_path, how)
    cv2.imwrite(str(tmp_path / "a_IUV.png"), _person_iuv())
    out = tmp_path / "out"
    for proc in (_predict(path, tmp_path / "a_IUV.png", "--out", out),
                 subprocess.run([sys.executable, "-m", "mocagen", "evaluate", str(path), str(fake_dataset), "--max-frames", "2"],
                                capture_output=True, text=True)):  # fmt: skip
        assert proc.returncode == 2, proc.stderr
        assert proc.stderr.startswith(f"error: {path}:model") and proc.stderr.count("\n") == 1, proc.stderr
    assert not out.exists() and not (tmp_path / "metrics-test.json").exists()


def test_two_inputs_of_one_name_are_refused_before_writing(ckpt, tmp_path):
    for d in ("dup1", "dup2"):
        (tmp_path / d).mkdir()
        cv2.imwrite(str(tmp_path / d / "demo_im_IUV.png"), _person_iuv())
    out = tmp_path / "od"
    a, b = tmp_path / "dup1" / "demo_im_IUV.png", tmp_path / "dup2" / "demo_im_IUV.png"
    proc = _predict(ckpt, a, b, "--out", out)
    assert proc.returncode == 2
    assert proc.stderr == (f"error: {b}: expected an output NAME of its own in {out}, found NAME 'demo_im' of {a} too. "
                           "rename one of them; predict writes NAME-K.json, NAME-K.obj and NAME-overlay.png\n")
    assert not out.exists()
    proc = _predict(ckpt, a, "--out", out)  # one of them alone is fine
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in out.iterdir()) == ["demo_im-0.json", "demo_im-0.obj", "demo_im-overlay.png"]


def test_image_ids_name_files_inside_out(ckpt, tmp_path):
    iuv = _person_iuv()
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(iuv[..., ::-1]))
    det = {"category_id": 1, "bbox": [0, 0, iuv.shape[1], iuv.shape[0]], "score": 0.99,
           "uv_shape": [3, *iuv.shape[:2]], "uv_data": base64.b64encode(buf.tobytes()).decode()}  # fmt: skip
    sub = tmp_path / "in"
    sub.mkdir()
    path = sub / "res.json"
    path.write_text(json.dumps([{**det, "image_id": "x/../../escaped"}, {**det, "image_id": "a/b"}]))
    out = tmp_path / "deep" / "out"
    proc = _predict(ckpt, path, "--out", out)
    assert proc.returncode == 0, proc.stderr
    written = sorted(p.name for p in out.iterdir())
    assert [n for n in written if not n.endswith(".png")] == ["res-a_b-0.json", "res-a_b-0.obj", "res-x_escaped-0.json",
                                                              "res-x_escaped-0.obj"], written  # fmt: skip
    assert sorted(p.name for p in tmp_path.iterdir()) == ["deep", "in"] and sorted(p.name for p in sub.iterdir()) == ["res.json"]
    path.write_text(json.dumps([{**det, "image_id": [1]}]))
    proc = _predict(ckpt, path, "--out", tmp_path / "o2")
    assert proc.returncode == 2
    assert proc.stderr == f"error: {path}:[0].image_id: expected a string or an int, found [1]\n"


def test_checkpoint_of_another_template_is_refused_exit_2(ckpt, tmp_path):
    """A checkpoint whose template_hash is not the loaded template's: one line naming the
    checkpoint, both hashes and the --template fix, exit 2, nothing written."""
    state = torch.load(ckpt, weights_only=True)
    state["template_hash"] = "f" * 64
    path = tmp_path / "other.pt"
    torch.save(state, path)
    cv2.imwrite(str(tmp_path / "a_IUV.png"), _person_iuv())
    out = tmp_path / "out"
    proc = _predict(path, tmp_path / "a_IUV.png", "--out", out)
    assert proc.returncode == 2, proc.stderr
    line = proc.stderr.strip()
    assert line.startswith(f"error: {path}:template_hash: expected the template it was trained on (ffffffffffff...), found ")
    assert line.endswith("Pass --template with the one it was trained on") and proc.stderr.count("\n") == 1, line
    assert not out.exists()
