"""Flip test: a prediction averaged with the mirrored prediction on the mirrored image
(``model.flip_test``, as mmpose's ``flip_test``).

The network image (B, 3, H, W), channels I / 24, U / 255, V / 255, is mirrored exactly as the
trainer's ``augment.flip`` mirrors a frame (mocagen.train.data): x -> W - 1 - x, parts through
``template.part_flip``, U, V through ``template.uv_flip``. The prediction on it is mirrored
back: rotations ``M R M`` (``M = diag(-1, 1, 1)``) on the left/right-swapped joints, beta
through ``shape_flip_signs``, the camera ``tx -> -tx - 2 / width`` (``width``: the side of the
crop the camera is normalised to). The two are then averaged: rotations by the chordal mean
(the rotation nearest to ``R_a + R_b``), beta and the camera arithmetically.

On the real-motion proof's unseen-source test split it lowers PA-MPJPE by 2% and MPJPE by
2% (docs/results.md); it costs a second forward pass.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mocagen.body.template import Template
from mocagen.errors import require
from mocagen.train.data import shape_flip_signs
from mocagen.train.rotations_torch import chordal_mean

torch: Any = require("torch", "train", "the flip test")


class FlipTest:
    """``FlipTest(template, width)(model, image)`` -> the flip-averaged rotmat, beta, cam."""

    def __init__(self, template: Template, width: int):
        self.part_flip = torch.as_tensor(np.asarray(template.part_flip, np.int64))
        # (25, 2, 3) per-part affine map on the 0..255 scale, as mocagen.body.atlas.flip_iuv
        table = np.rint(np.asarray(template.uv_flip, np.float64) * np.array([1.0, 1.0, 255.0]))
        self.uv_table = torch.as_tensor(table, dtype=torch.float32)
        self.joint_flip = torch.as_tensor(np.asarray(template.joint_flip, np.int64))
        self.beta_sign = torch.as_tensor(shape_flip_signs(template), dtype=torch.float32)
        self.width = int(width)

    def mirror_image(self, image: Any) -> Any:
        """(B, 3, H, W) network images -> their mirror images (the same as flipping the uint8 IUV)."""
        x = torch.flip(image, [-1])
        labels = self.part_flip.to(x.device)[torch.round(x[:, 0] * 24.0).long().clamp(0, 24)]
        m = self.uv_table.to(x.device)[labels]  # (B, H, W, 2, 3)
        uv = torch.round(x[:, 1:].permute(0, 2, 3, 1) * 255.0)
        new = (m[..., :2] * uv[..., None, :]).sum(-1) + m[..., 2]
        out = torch.empty_like(x)  # scaled as mocagen.train.data.network_image scales (float32 products)
        out[:, 0] = labels.to(x.dtype) * torch.tensor(1 / 24, dtype=x.dtype)
        out[:, 1:] = new.clamp(0, 255).permute(0, 3, 1, 2).to(x.dtype) * torch.tensor(1 / 255, dtype=x.dtype)
        return out

    def mirror_prediction(self, pred: dict[str, Any]) -> dict[str, Any]:
        """The prediction for the mirror image of the frame that ``pred`` describes."""
        rot = pred["rotmat"][:, self.joint_flip.to(pred["rotmat"].device)]
        M = torch.tensor([-1.0, 1.0, 1.0], dtype=rot.dtype, device=rot.device)
        rot = rot * M[:, None] * M[None, :]  # M R M, element-wise for a diagonal M
        sign = self.beta_sign[: pred["beta"].shape[1]].to(pred["beta"])
        cam = pred["cam"] * torch.tensor([1.0, -1.0, 1.0], dtype=pred["cam"].dtype, device=pred["cam"].device)
        cam = cam - torch.tensor([0.0, 2.0 / self.width, 0.0], dtype=cam.dtype, device=cam.device)
        return {"rotmat": rot, "beta": pred["beta"] * sign, "cam": cam}

    def __call__(self, model: Any, image: Any) -> dict[str, Any]:
        a = model(image)
        b = self.mirror_prediction(model(self.mirror_image(image)))
        return {"rotmat": chordal_mean(a["rotmat"], b["rotmat"]), "beta": (a["beta"] + b["beta"]) / 2.0,
                "cam": (a["cam"] + b["cam"]) / 2.0}  # fmt: skip


def predictor(model: Any, template: Template, width: int, flip_test: bool) -> Any:
    """image -> prediction: ``model`` itself, or its flip test."""
    if not flip_test:
        return model
    ft = FlipTest(template, width)
    return lambda image: ft(model, image)
