"""Render-and-compare of a predicted body against its input crop: the fit score that says
when not to trust a prediction, and ``--refine``'s test-time optimisation.

Fit score (each in [0, 1], higher is better; ``fit`` is their mean):

* ``fg_iou``: foreground IoU of the predicted body's hard render and the input's
  foreground, on the ``res`` x ``res`` grid (the input reduced by block majority, as the
  trainer's part masks), inside the box of the input's foreground (``evidence``);
* ``part_iou``: mean IoU over the DensePose parts present in either, inside that box;
* ``match_share``: the share of ``match``'s correspondences (input pixel -> template vertex)
  whose vertex the predicted body projects within ``k_px`` crop pixels of the pixel.

The camera scored and written is ``correspondence_cameras``, the one that puts the predicted
body on the input's dense correspondences (the network's own camera is kept beside it).

Refinement starts from the network's prediction with that camera and minimises, over the 58
rotations (6-D form), beta and the camera, the fit loss = the trainer's part-mask term ``L_msk`` (soft
render vs the input's part masks, inside the same box) + the L1 distance, in normalised crop units, of the
projected matched vertices to their pixels; kept plausible by the checkpoint's
discriminators (LSGAN generator term), a pull to the starting beta and a pull to the
starting rotations (``ROT_PULL``). Adam steps every parameter by about ``lr`` whatever the
size of its gradient, so without the rotation pull the joints the input barely shows (hand,
foot and wrist twist) drift as far as the ones it shows: on motion sources the network never
saw, 20 steps without it raised the hands' rotation error from 15-16 to 25 deg and the feet's
from 4-5 to 9-12 (docs/results.md, "Refinement and the joints the input does not show").
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np

from mocagen.errors import require
from mocagen.geometry.projection import fit_weak_perspective
from mocagen.train.data import part_masks
from mocagen.train.losses import lsgan_generator, mask_loss, posed
from mocagen.train.match import Matcher
from mocagen.train.render_torch import weak_perspective
from mocagen.train.rotations_torch import matrix_to_rot6d, rot6d_to_matrix

torch: Any = require("torch", "train", "mocagen predict")


@dataclass
class Target:
    """What a prediction is compared with, for B crops of side S.

    Attributes:
        labels: (B, res, res) int64 input part labels (block majority); parts: (B, 25, res, res)
            float32 their fractions; corr_xy: list of (N_b, 2) float32 matched pixels in normalised
            crop coordinates; corr_vertex: list of (N_b,) int64 their template vertices; size: S;
        valid: (B, res, res) bool, the blocks inside the person's box (``evidence``), or None
            for every block.
    """

    labels: np.ndarray
    parts: np.ndarray
    corr_xy: list[np.ndarray]
    corr_vertex: list[np.ndarray]
    size: int
    valid: np.ndarray | None = None


def evidence(labels: np.ndarray, res: int) -> np.ndarray:
    """labels (S, S) of one crop -> (res, res) bool: the blocks at least half inside the box
    of its foreground.

    DensePose labels pixels inside a person's detection box only, and that box ends where the
    person stops being visible: at the image's edge, the detector's box or an occluder. A
    body part rendered beyond the box is neither confirmed nor contradicted by the input, so
    the fit score and refinement compare inside the box alone. Built crops follow the same
    rule, so their scores compare with real input's.
    """
    ys, xs = np.nonzero(labels > 0)
    inside = np.zeros(labels.shape, np.uint8)
    if len(ys):
        inside[ys.min() : ys.max() + 1, xs.min() : xs.max() + 1] = 1
    return part_masks(inside, res)[1] >= 0.5


def make_target(crops: np.ndarray, matcher: Matcher, res: int) -> Target:
    """crops (B, S, S, 3) uint8 IUV -> the Target of each."""
    S = crops.shape[1]
    parts = np.stack([part_masks(c[..., 0], res) for c in crops])
    valid = np.stack([evidence(c[..., 0], res) for c in crops]) if len(crops) else np.zeros((0, res, res), bool)
    xy, vert = [], []
    for c in crops:
        m = matcher.match(c)
        xy.append((2.0 * m.pixels.astype(np.float32) / S - 1.0).astype(np.float32))
        vert.append(m.vertices.astype(np.int64))
    return Target(parts.argmax(1), parts, xy, vert, S, valid)


def fit_scores(verts: Any, cam: Any, target: Target, renderer: Any, k_px: float) -> list[dict[str, float]]:
    """verts (B, V, 3) pelvis-relative camera-axes vertices, cam (B, 3) -> per crop
    fg_iou, part_iou, match_share and fit (their mean)."""
    with torch.no_grad():
        pred = renderer.hard(verts, cam)["I"].cpu().numpy()
        proj = weak_perspective(verts, cam).cpu().numpy()
    out = []
    for b in range(len(pred)):
        p, g = pred[b], target.labels[b]
        if target.valid is not None:
            p, g = p[target.valid[b]], g[target.valid[b]]
        fg_union = ((p > 0) | (g > 0)).sum()
        fg = float(((p > 0) & (g > 0)).sum() / fg_union) if fg_union else 0.0
        ious = [((p == k) & (g == k)).sum() / ((p == k) | (g == k)).sum() for k in range(1, 25)
                if ((p == k) | (g == k)).any()]  # fmt: skip
        part = float(np.mean(ious)) if ious else 0.0
        v = target.corr_vertex[b]
        if len(v):
            d_px = np.linalg.norm(proj[b, v] - target.corr_xy[b], axis=1) * target.size / 2.0
            share = float((d_px <= k_px).mean())
        else:
            share = 0.0
        out.append({"fg_iou": fg, "part_iou": part, "match_share": share, "fit": float(np.mean([fg, part, share]))})
    return out


def correspondence_cameras(verts: Any, cam: Any, target: Target, min_pairs: int = 20, rounds: int = 5,
                           trim: float = 2.0) -> Any:  # fmt: skip
    """The weak-perspective camera of each crop that puts its body on the input's dense
    correspondences: (B, 3) ``(s, tx, ty)``.

    The network predicts the camera from the crop alone, and the crop's scale says little
    about the body's when part of the person is hidden. With the pose and shape predicted,
    the camera is linear in the correspondences (``match``: pixel -> template vertex), so it is
    solved exactly (``geometry.projection.fit_weak_perspective``), then solved again on the
    pairs within ``trim`` times the median residual (labels that ``match`` took from a
    swapped or stray part), ``rounds`` solves in all. With a third of the pairs on random
    vertices, 5 solves at 2x left the scale of tests/train/test_predict.py's bodies within
    0.3%, 3 solves at 2.5x 7% off. A crop with fewer than ``min_pairs`` pairs, or whose
    solution is not a positive scale, keeps its camera from ``cam``.
    """
    out = cam.detach().clone()
    V = verts.detach().cpu().double().numpy()
    for b in range(len(V)):
        idx, xy = target.corr_vertex[b], target.corr_xy[b].astype(np.float64)
        if len(idx) < min_pairs:
            continue
        X, keep = V[b, idx], np.ones(len(idx), bool)
        for _ in range(rounds):
            sol, _ = fit_weak_perspective(X[keep], xy[keep])
            r = np.linalg.norm(sol[0] * X[:, :2] + sol[1:] - xy, axis=1)
            keep = r <= trim * np.median(r) + 1e-9
            if keep.sum() < min_pairs:
                break
        if np.isfinite(sol).all() and sol[0] > 0:
            out[b] = torch.as_tensor(sol, dtype=out.dtype, device=out.device)
    return out


def fit_loss(verts: Any, cam: Any, target: Target, renderer: Any, gt_parts: Any) -> Any:
    """(B,) part-mask term + correspondence L1 (normalised crop units) of each crop."""
    parts = renderer(verts, cam)["parts"]
    if target.valid is not None:
        inside = torch.as_tensor(target.valid, dtype=parts.dtype, device=parts.device)[:, None]
        parts, gt_parts = parts * inside, gt_parts * inside
    msk = torch.stack([mask_loss(parts[b : b + 1], gt_parts[b : b + 1]) for b in range(len(verts))])
    proj = weak_perspective(verts, cam)
    corr = []
    for b, (xy, v) in enumerate(zip(target.corr_xy, target.corr_vertex, strict=True)):
        if len(v):
            d = (proj[b, torch.as_tensor(v, device=verts.device)] - torch.as_tensor(xy, device=verts.device)).abs().sum(-1)
            corr.append(d.mean())
        else:
            corr.append(torch.zeros((), device=verts.device))
    return msk + torch.stack(corr)


ROT_PULL = 1.0  # weight of sum over joints of |rot6 - rot6 at the start|^2, per crop


def refine(body: Any, renderer: Any, disc: Any, pred: dict[str, Any], target: Target, steps: int,
           lr: float = 0.01, prior: float = 0.1, rot_pull: float = ROT_PULL) -> tuple[dict[str, Any], list[float]]:  # fmt: skip
    """``steps`` Adam steps on rotations, beta and camera from ``pred`` (rotmat, beta, cam).

    Returns the refined prediction and the mean fit loss over the crops before each step and
    after the last (``steps + 1`` values); ``refine_crops`` gives each crop's own.
    """
    out, losses = refine_crops(body, renderer, disc, pred, target, steps, lr, prior, rot_pull)
    return out, [float(x) for x in losses.mean(1)]


def refine_crops(body: Any, renderer: Any, disc: Any, pred: dict[str, Any], target: Target, steps: int,
                 lr: float = 0.01, prior: float = 0.1, rot_pull: float = ROT_PULL) -> tuple[dict[str, Any], np.ndarray]:  # fmt: skip
    """``refine``, with the fit loss of each crop: (steps + 1, B) float64, before each step and
    after the last. Every term of the objective is a sum over crops of a term of one crop, so
    a crop refines as it would alone."""
    dev = pred["beta"].device
    with _deterministic(dev.type == "cpu"):
        return _refine_crops(body, renderer, disc, pred, target, steps, lr, prior, rot_pull, dev)


@contextmanager
def _deterministic(on: bool) -> Iterator[None]:
    """torch's deterministic kernels while ``on``: on a CPU with several threads the gradient
    of the vertex gathers otherwise adds in thread order, and 20 Adam steps turn its 1e-8
    differences into 0.1 rad. Results still differ between thread counts."""
    if not on:
        yield
        return
    prev, warn_only = torch.are_deterministic_algorithms_enabled(), torch.is_deterministic_algorithms_warn_only_enabled()
    torch.use_deterministic_algorithms(True)
    try:
        yield
    finally:
        torch.use_deterministic_algorithms(prev, warn_only=warn_only)


def _refine_crops(body: Any, renderer: Any, disc: Any, pred: dict[str, Any], target: Target, steps: int,
                  lr: float, prior: float, rot_pull: float, dev: Any) -> tuple[dict[str, Any], np.ndarray]:  # fmt: skip
    rot0 = matrix_to_rot6d(pred["rotmat"].detach())
    rot6 = rot0.clone().requires_grad_(True)
    beta0 = pred["beta"].detach()
    beta = beta0.clone().requires_grad_(True)
    cam = pred["cam"].detach().clone().requires_grad_(True)
    gt = torch.as_tensor(target.parts, device=dev)
    opt = torch.optim.Adam([rot6, beta, cam], lr=lr)
    history = []
    for step in range(steps + 1):
        rot = rot6d_to_matrix(rot6)
        v, _ = posed(body, rot, beta)
        fit = fit_loss(v, cam, target, renderer, gt)
        history.append(fit.detach().cpu().double().numpy())
        if step == steps:
            break
        loss = fit.sum()
        if disc is not None and prior > 0:
            loss = loss + prior * len(v) * lsgan_generator(disc(rot, beta))
        loss = loss + prior * ((beta - beta0) ** 2).mean(1).sum()
        if rot_pull > 0:
            loss = loss + rot_pull * ((rot6 - rot0) ** 2).sum()
        opt.zero_grad()
        loss.backward()
        opt.step()
    out = {"rotmat": rot6d_to_matrix(rot6).detach(), "beta": beta.detach(), "cam": cam.detach()}
    return out, np.stack(history)
