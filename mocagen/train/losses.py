"""The DenseRaC losses: L = L_rac + 1[L_rec] + 1[L_rgr], L_rac = L_rpj + L_msk + L_adv.

All terms are per-batch scalars; ``1[.]`` is the per-sample annotation flag
(``has_3d``, ``has_smpl``). Weights multiply the terms in :func:`generator_losses`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from mocagen.errors import require
from mocagen.train.render_torch import weak_perspective

torch: Any = require("torch", "train", "the DenseRaC trainer")

PELVIS = 1
TERMS = ("rpj", "msk", "adv", "rec", "rgr")


@dataclass
class LossWeights:
    """Weight of each term (config section ``loss``); 0 turns a term off.

    Attributes:
        rpj: L1 reprojection of dense correspondences (face_id + barycentrics) and 2-D joints.
        msk: sum over the 24 parts of 1 - soft IoU of rendered and input part masks.
        adv: least-squares GAN loss of the pose and shape discriminators (generator side).
        rec: squared error of pelvis-relative 3-D joints, metres^2.
        rgr: squared error of [rotation matrices of theta, beta, camera].
        rgr_pose, rgr_shape, rgr_cam: the weights of its three parts inside L_rgr: the
            squared Frobenius error of the 58 rotation matrices (mean over joints), the mean
            squared error of the 50 betas and of (s, tx, ty).
    """

    rpj: float = 1.0
    msk: float = 0.05
    adv: float = 0.01
    rec: float = 10.0
    rgr: float = 1.0
    rgr_pose: float = 1.0
    rgr_shape: float = 1.0
    rgr_cam: float = 1.0

    def enabled(self, term: str) -> bool:
        return float(getattr(self, term)) > 0.0


def posed(body: Any, rotmat: Any, beta: Any) -> tuple[Any, Any]:
    """Pelvis-relative camera-axes vertices (B, V, 3) and joints (B, 58, 3)."""
    v, j = body(rotmat, beta)
    return v - j[:, PELVIS : PELVIS + 1], j - j[:, PELVIS : PELVIS + 1]


def _masked_mean(x: Any, w: Any) -> Any:
    return (x * w).sum() / w.sum().clamp_min(1.0)


def reprojection_loss(verts: Any, joints: Any, cam: Any, batch: dict[str, Any]) -> Any:
    """L1 in normalised crop coordinates: dense correspondences (when present) + visible 2-D joints."""
    j2 = weak_perspective(joints, cam)
    loss = _masked_mean((j2 - batch["joints2d"]).abs().sum(-1), batch["vis"])
    if "corr_tri" in batch:
        B, N, _ = batch["corr_tri"].shape
        tri = verts[torch.arange(B, device=verts.device)[:, None, None], batch["corr_tri"]]  # (B, N, 3, 3)
        pts = (tri * batch["corr_bary"][..., None]).sum(2)
        loss = loss + _masked_mean((weak_perspective(pts, cam) - batch["corr_xy"]).abs().sum(-1), batch["corr_w"])
    return loss


def mask_loss(parts: Any, gt_parts: Any) -> Any:
    """parts, gt_parts (B, 25, R, R): mean over the batch of sum over parts 1..24 of 1 - soft IoU.

    Parts absent from both (union below 0.5 px) contribute nothing.
    """
    P, G = parts[:, 1:], gt_parts[:, 1:]
    inter = (P * G).sum((2, 3))
    union = (P + G - P * G).sum((2, 3))
    present = union > 0.5
    iou = inter / union.clamp_min(1e-6)
    return ((1.0 - iou) * present).sum(1).mean()


def lsgan_generator(scores: tuple[Any, ...]) -> Any:
    return sum(((s - 1.0) ** 2).mean() for s in scores)


def lsgan_discriminator(real: tuple[Any, ...], fake: tuple[Any, ...]) -> Any:
    return sum(((r - 1.0) ** 2).mean() + (f**2).mean() for r, f in zip(real, fake, strict=True))


def generator_losses(pred: dict[str, Any], batch: dict[str, Any], body: Any, renderer: Any, disc: Any,
                     weights: LossWeights) -> dict[str, Any]:  # fmt: skip
    """Every enabled term (unweighted) and ``total`` (weighted sum) as scalar tensors."""
    verts, joints = posed(body, pred["rotmat"], pred["beta"])
    out: dict[str, Any] = {}
    if weights.enabled("rpj"):
        out["rpj"] = reprojection_loss(verts, joints, pred["cam"], batch)
    if weights.enabled("msk"):
        out["msk"] = mask_loss(renderer(verts, pred["cam"])["parts"], batch["gt_parts"])
    if weights.enabled("adv"):
        out["adv"] = lsgan_generator(disc(pred["rotmat"], pred["beta"]))
    if weights.enabled("rec"):
        err = ((joints - batch["joints3d"]) ** 2).sum(-1).mean(-1)
        out["rec"] = _masked_mean(err, batch["has_3d"])
    if weights.enabled("rgr"):
        e_rot = ((pred["rotmat"] - batch["rotmat"]) ** 2).sum((-1, -2)).mean(-1)
        if "rotmat_stats_heads" in pred:  # model.pose_reader stats | mean: each of the second reader's MLPs' own
            heads = pred["rotmat_stats_heads"]  # rotation error, averaged over them
            e_rot = e_rot + ((heads - batch["rotmat"][:, None]) ** 2).sum((-1, -2)).mean((-1, -2))
        e_beta = ((pred["beta"] - batch["beta"]) ** 2).mean(-1)
        e_cam = ((pred["cam"] - batch["cam"]) ** 2).mean(-1)
        e = weights.rgr_pose * e_rot + weights.rgr_shape * e_beta + weights.rgr_cam * e_cam
        out["rgr"] = _masked_mean(e, batch["has_smpl"])
    out["total"] = sum(getattr(weights, k) * v for k, v in out.items())
    return out
