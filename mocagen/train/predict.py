"""``mocagen predict``: a trained checkpoint on DensePose output -> 3-D bodies.

Per person (``mocagen.train.densepose_io`` finds and crops them): the network's pose (58
axis-angles, the root in camera axes), beta (50), weak-perspective camera, the body's 58
joints in 3-D, 2-D joints in image pixels (all 58 and the SMPL-24, LSP-14, COCO-17
subsets), the fit score (``mocagen.train.fit``) and, with ``refine`` > 0, the same after
test-time optimisation. The crop is the builder's (``person_px`` of ``crop_size``) and the
network input is made from it as from a shard frame (``data.network_image``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mocagen.body.regressors import COCO17_NAMES, LSP14_JOINTS
from mocagen.body.skeleton import SMPL24_NAMES
from mocagen.body.template import Template, load_template
from mocagen.errors import ShardError, require
from mocagen.geometry.rotations import matrix_to_axis_angle
from mocagen.train.data import network_image
from mocagen.train.densepose_io import Person, crop_person
from mocagen.train.evaluate import config_from_json
from mocagen.train.fit import Target, fit_scores, make_target, refine
from mocagen.train.losses import posed
from mocagen.train.match import Matcher
from mocagen.train.model import DenseRaC, Discriminators
from mocagen.train.render_torch import SoftRenderer
from mocagen.train.trainer import load_checkpoint

torch: Any = require("torch", "train", "mocagen predict")

PERSON_SHARE = 165.0 / 224.0  # the centre of the builder's default person_px range, as a share of the crop


@dataclass
class Predictor:
    """A checkpoint ready to predict: model, discriminators, body, renderers, matcher."""

    template: Template
    model: Any
    disc: Any
    body: Any
    hard: Any
    soft: Any
    matcher: Matcher
    input_res: int
    crop_size: int
    person_px: float
    k_px: float


def load_predictor(ckpt: str | Path, template_path: str | None = None, crop_size: int | None = None,
                   person_px: float | None = None, k_px: float | None = None) -> Predictor:  # fmt: skip
    """The checkpoint's model on CPU, with the template it was trained on (or ``template_path``).

    crop_size: crop side (default: the network's input_res); person_px: the person's box side
    in it (default: PERSON_SHARE of it); k_px: match_share radius in crop pixels (default 4%).
    """
    state = load_checkpoint(ckpt)
    cfg = config_from_json(state["config_json"], {"device": "cpu"}, str(ckpt))
    template = load_template(template_path or cfg.data.template)
    want = str(state.get("template_hash", ""))
    if want and template.content_hash and want != template.content_hash:
        raise ShardError(f"{ckpt}: trained on template {want[:12]}..., the template loaded "
                         f"({template_path or cfg.data.template or 'default'}) is {template.content_hash[:12]}...; "
                         "pass --template with the one it was trained on")  # fmt: skip
    m = cfg.model
    model = DenseRaC(m.backbone, m.iterations, m.hidden, m.encoding, m.dropout, m.part_stats)
    model.load_state_dict(state["model"])
    model.eval()
    disc = None
    if "disc" in state:
        disc = Discriminators()
        disc.load_state_dict(state["disc"])
        disc.eval()
        for p in disc.parameters():
            p.requires_grad_(False)
    from mocagen.train.body_torch import BodyModel

    S = int(crop_size or cfg.data.input_res)
    res = min(cfg.data.render_res, S)
    r = cfg.render
    hard = SoftRenderer(template, res, S, r.samples * 4)
    soft = SoftRenderer(template, res, S, r.samples, r.sigma, r.radius, r.gamma, kernel=r.kernel, ramp=r.ramp)
    return Predictor(template, model, disc, BodyModel(template), hard, soft, Matcher(template, min_pairs=0),
                     cfg.data.input_res, S, float(person_px or PERSON_SHARE * S),
                     float(k_px if k_px is not None else 0.04 * S))  # fmt: skip


def predict_crops(pr: Predictor, crops: np.ndarray) -> dict[str, Any]:
    """crops (B, S, S, 3) uint8 IUV -> rotmat (B, 58, 3, 3), beta (B, 50), cam (B, 3) tensors."""
    image = torch.as_tensor(np.stack([network_image(c, pr.input_res) for c in crops]))
    with torch.no_grad():
        return {k: v.float() for k, v in pr.model(image).items()}


def crop_cameras(cam: np.ndarray, box: np.ndarray, S: int) -> dict[str, list[float]]:
    """(3,) weak perspective (s, tx, ty) in normalised crop units -> ``u = s X + t`` in crop and in
    image pixels (X camera-aligned, pelvis-relative metres; image u = x0 + (u_crop + 0.5) / k)."""
    k = S / (box[2] - box[0])
    s_c, t_c = cam[0] * S / 2.0, (cam[1:] + 1.0) * S / 2.0
    return {"crop_px": [float(s_c), *map(float, t_c)],
            "image_px": [float(s_c / k), *map(float, box[:2] + (t_c + 0.5) / k)]}  # fmt: skip


def to_image_px(xy_n: np.ndarray, box: np.ndarray, S: int) -> np.ndarray:
    """(N, 2) normalised crop coordinates -> (N, 2) image pixels."""
    k = S / (box[2] - box[0])
    return box[:2] + ((xy_n + 1.0) * S / 2.0 + 0.5) / k


def _named(names: tuple[str, ...], pts: np.ndarray) -> dict[str, list[float]]:
    return {n: [round(float(x), 2), round(float(y), 2)] for n, (x, y) in zip(names, pts, strict=True)}


def person_record(pr: Predictor, person: Person, box: np.ndarray, pred: dict[str, Any], b: int,
                  verts: np.ndarray, joints: np.ndarray) -> dict[str, Any]:  # fmt: skip
    """The NAME-K.json object of crop b (verts (V, 3), joints (58, 3) pelvis-relative camera axes)."""
    t, S = pr.template, pr.crop_size
    cam = pred["cam"][b].cpu().numpy().astype(np.float64)

    def image_xy(P: np.ndarray) -> np.ndarray:
        return to_image_px(cam[0] * P[:, :2] + cam[1:], box, S)

    j2 = image_xy(joints)
    smpl24 = np.asarray(t.smpl24_index, np.int64)
    lsp = image_xy(np.asarray(t.lsp14_regressor @ verts))
    coco = image_xy(np.asarray(t.coco17_regressor @ verts))
    return {
        "image": person.name, "person": person.index, "score": person.score, "pixels": person.pixels,
        "crop_box": [round(float(v), 3) for v in box], "crop_size": S, "person_px": pr.person_px,
        "pose": np.round(matrix_to_axis_angle(pred["rotmat"][b].cpu().numpy().astype(np.float64)), 6).tolist(),
        "betas": np.round(pred["beta"][b].cpu().numpy().astype(np.float64), 6).tolist(),
        "camera": {"weak_perspective": [float(v) for v in cam], **crop_cameras(cam, box, S)},
        "joint_names": list(t.joint_names),
        "joints3d": np.round(joints, 5).tolist(),
        "joints2d": np.round(j2, 2).tolist(),
        "smpl24": _named(SMPL24_NAMES, j2[smpl24]), "lsp14": _named(LSP14_JOINTS, lsp), "coco17": _named(COCO17_NAMES, coco),
    }  # fmt: skip


@dataclass
class Prediction:
    """People of one run: records (NAME-K.json objects), vertices (B, V, 3), crops, boxes."""

    records: list[dict[str, Any]]
    vertices: np.ndarray
    crops: np.ndarray
    boxes: np.ndarray
    people: list[Person]


def predict_people(pr: Predictor, people: list[Person], refine_steps: int = 0) -> Prediction:
    """Crop, predict, score (and refine) every person."""
    if not people:
        return Prediction([], np.zeros((0, pr.template.num_vertices, 3)), np.zeros((0, pr.crop_size, pr.crop_size, 3), np.uint8),
                          np.zeros((0, 4)), [])  # fmt: skip
    t0 = time.perf_counter()
    cropped = [crop_person(q.iuv, pr.crop_size, pr.person_px) for q in people]
    crops, boxes = np.stack([c for c, _ in cropped]), np.stack([b for _, b in cropped])
    pred = predict_crops(pr, crops)
    target = make_target(crops, pr.matcher, pr.hard.res)
    v, j = posed(pr.body, pred["rotmat"], pred["beta"])
    fits = fit_scores(v, pred["cam"], target, pr.hard, pr.k_px)
    history: list[float] = []
    if refine_steps > 0:
        net_fits = fits
        pred, history = refine(pr.body, pr.soft, pr.disc, pred, target, refine_steps)
        with torch.no_grad():
            v, j = posed(pr.body, pred["rotmat"], pred["beta"])
        fits = fit_scores(v, pred["cam"], target, pr.hard, pr.k_px)
    seconds = (time.perf_counter() - t0) / len(people)
    V, J = v.detach().cpu().numpy().astype(np.float64), j.detach().cpu().numpy().astype(np.float64)
    records = []
    for b, q in enumerate(people):
        rec = person_record(pr, q, boxes[b], pred, b, V[b], J[b])
        rec["fit"] = {k: round(x, 4) for k, x in fits[b].items()}
        if refine_steps > 0:
            rec["fit_network"] = {k: round(x, 4) for k, x in net_fits[b].items()}
            rec["refine"] = {"steps": refine_steps, "fit_loss_start": _r(history[0]), "fit_loss_end": _r(history[-1])}
        rec["seconds"] = round(seconds, 3)
        records.append(rec)
    return Prediction(records, V, crops, boxes, people)


def _r(x: float) -> float | None:
    return round(x, 5) if math.isfinite(x) else None


def target_of(pr: Predictor, crops: np.ndarray) -> Target:
    """The fit target of crops (B, S, S, 3), for callers that score predictions of their own."""
    return make_target(crops, pr.matcher, pr.hard.res)
