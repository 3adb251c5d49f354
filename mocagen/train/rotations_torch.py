"""Rotation conversions in torch (vectorized over leading axes).

Same conventions as :mod:`mocagen.geometry.rotations`: matrices act on column vectors,
axis-angle is ``axis * angle``. The 6-D form is the first two columns of the matrix
(Zhou et al. 2019), continuous and so suited to regression.
"""

from __future__ import annotations

from typing import Any

from mocagen.errors import require

torch: Any = require("torch", "train", "the DenseRaC trainer")


def axis_angle_to_matrix(aa: Any) -> Any:
    """Rodrigues. aa: (..., 3) -> (..., 3, 3); differentiable, safe at angle 0."""
    angle2 = (aa * aa).sum(-1, keepdim=True)
    angle = torch.sqrt(angle2.clamp_min(1e-24))
    small = angle2 < 1e-12
    # sin(a)/a and (1-cos a)/a^2, with their Taylor series near 0
    sinc = torch.where(small, 1.0 - angle2 / 6.0, torch.sin(angle) / angle)
    cosc = torch.where(small, 0.5 - angle2 / 24.0, (1.0 - torch.cos(angle)) / angle2.clamp_min(1e-24))
    x, y, z = aa[..., 0:1], aa[..., 1:2], aa[..., 2:3]
    zero = torch.zeros_like(x)
    K = torch.cat([zero, -z, y, z, zero, -x, -y, x, zero], -1).reshape(aa.shape[:-1] + (3, 3))
    eye = torch.eye(3, dtype=aa.dtype, device=aa.device).expand_as(K)
    return eye + sinc[..., None] * K + cosc[..., None] * (K @ K)


def rot6d_to_matrix(d6: Any) -> Any:
    """(..., 6) -> (..., 3, 3) by Gram-Schmidt; columns are (b1, b2, b1 x b2)."""
    a1, a2 = d6[..., 0:3], d6[..., 3:6]
    b1 = torch.nn.functional.normalize(a1, dim=-1, eps=1e-8)
    b2 = torch.nn.functional.normalize(a2 - (b1 * a2).sum(-1, keepdim=True) * b1, dim=-1, eps=1e-8)
    b3 = torch.cross(b1, b2, dim=-1)
    return torch.stack([b1, b2, b3], dim=-1)


def matrix_to_rot6d(m: Any) -> Any:
    """(..., 3, 3) -> (..., 6): first column then second column."""
    return torch.cat([m[..., :, 0], m[..., :, 1]], dim=-1)


def chordal_mean(*rots: Any) -> Any:
    """(..., 3, 3) the rotation nearest (Frobenius) to the sum of ``rots``: their chordal mean."""
    U, _, Vt = torch.linalg.svd(sum(rots[1:], rots[0]))
    d = torch.det(U @ Vt)
    D = torch.diag_embed(torch.stack([torch.ones_like(d), torch.ones_like(d), d], -1))
    return U @ D @ Vt
