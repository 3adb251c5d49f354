"""Torch port of the template's forward kinematics and linear blend skinning.

Matches :func:`mocagen.body.lbs.pose_body` (tested to 1e-5 m); batched over B bodies.
Skinning uses the dense (V, J) weight matrix: one (V, J) x (J, 12) product per body,
which on CPU beats a K-sparse gather at the template's size (58 joints).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mocagen.body.template import Template
from mocagen.errors import require

torch: Any = require("torch", "train", "the DenseRaC trainer")
nn: Any = torch.nn


def _depth_levels(parents: np.ndarray) -> list[np.ndarray]:
    depth = np.zeros(len(parents), dtype=np.int64)
    for i, p in enumerate(parents):
        depth[i] = 0 if p < 0 else depth[p] + 1
    return [np.flatnonzero(depth == d) for d in range(int(depth.max()) + 1)]


class BodyModel(nn.Module):
    """Differentiable template body.

    ``forward(rotmats (B, J, 3, 3), beta (B, b<=50), root_translation (B, 3) | None)``
    returns ``(vertices (B, V, 3), joints (B, J, 3))`` in the template's world frame
    (or whatever frame the root rotation maps into), float32.
    """

    def __init__(self, template: Template, num_betas: int | None = None) -> None:
        super().__init__()
        nb = template.num_betas if num_betas is None else min(num_betas, template.num_betas)
        self.num_betas = nb
        self.parents = np.asarray(template.parents, dtype=np.int64)
        self.levels = _depth_levels(self.parents)
        f32 = torch.float32
        self.register_buffer("v_template", torch.as_tensor(template.vertices, dtype=f32))
        self.register_buffer("shape_dirs", torch.as_tensor(template.shape_dirs[:nb], dtype=f32))
        self.register_buffer("j_template", torch.as_tensor(template.joint_template, dtype=f32))
        self.register_buffer("j_shape_dirs", torch.as_tensor(template.joint_shape_dirs[:nb], dtype=f32))
        self.register_buffer("skin", torch.as_tensor(template.skin_matrix.toarray(), dtype=f32))
        self.register_buffer("faces", torch.as_tensor(np.asarray(template.faces, dtype=np.int64)))
        self.register_buffer("parent_index", torch.as_tensor(np.maximum(self.parents, 0)))

    @property
    def num_joints(self) -> int:
        return len(self.parents)

    def shaped(self, beta: Any) -> tuple[Any, Any]:
        """beta (B, b) -> rest vertices (B, V, 3), rest joints (B, J, 3)."""
        b = beta[:, : self.num_betas]
        v = self.v_template + torch.einsum("bk,kvc->bvc", b, self.shape_dirs[: b.shape[1]])
        j = self.j_template + torch.einsum("bk,kjc->bjc", b, self.j_shape_dirs[: b.shape[1]])
        return v, j

    def world_transforms(self, rotmats: Any, rest_joints: Any, root_translation: Any | None) -> tuple[Any, Any]:
        """FK. rotmats (B, J, 3, 3), rest_joints (B, J, 3) -> world R (B, J, 3, 3), t (B, J, 3)."""
        # 1. Joint offsets from the parent at rest (root: its rest position + translation).
        rel = rest_joints - rest_joints[:, self.parent_index] * (torch.as_tensor(self.parents) >= 0)[None, :, None]
        if root_translation is not None:
            rel = torch.cat([rel[:, :1] + root_translation[:, None], rel[:, 1:]], dim=1)
        R: list[Any] = [None] * self.num_joints
        t: list[Any] = [None] * self.num_joints
        # 2. Level by level, every joint of a depth composed with its parent in one batched matmul.
        for level, idx in enumerate(self.levels):
            if level == 0:
                for j in idx:
                    R[j], t[j] = rotmats[:, j], rel[:, j]
                continue
            par = self.parents[idx]
            Rp = torch.stack([R[p] for p in par], 1)
            tp = torch.stack([t[p] for p in par], 1)
            Rw = Rp @ rotmats[:, idx]
            tw = tp + (Rp @ rel[:, idx, :, None])[..., 0]
            for k, j in enumerate(idx):
                R[j], t[j] = Rw[:, k], tw[:, k]
        return torch.stack(R, 1), torch.stack(t, 1)

    def forward(self, rotmats: Any, beta: Any, root_translation: Any | None = None) -> tuple[Any, Any]:
        B = rotmats.shape[0]
        v_rest, j_rest = self.shaped(beta)
        R, t = self.world_transforms(rotmats, j_rest, root_translation)
        # 3. Skinning transforms A_j = G_j @ T(-rest_j), blended per vertex by the (V, J) weights.
        ta = t - (R @ j_rest[..., None])[..., 0]
        A = torch.cat([R, ta[..., None]], dim=-1).reshape(B, self.num_joints, 12)
        blend = torch.einsum("vj,bjk->bvk", self.skin, A).reshape(B, -1, 3, 4)
        verts = (blend[..., :3] @ v_rest[..., None])[..., 0] + blend[..., 3]
        return verts, t
