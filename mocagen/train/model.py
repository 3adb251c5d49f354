"""The DenseRaC network: backbone -> feature -> iterative regressor, plus the two
discriminators of the adversarial prior.

Regressor (HMR-style): the concatenation [feature, current parameters] goes through
FC(1024) - ReLU - dropout - FC(1024) - ReLU - dropout - FC(P); the output is added to the
parameters; the same weights are applied ``iterations`` times starting from the mean
parameters. Parameters: pose as 58 rotations in 6-D form (348), beta (50), camera
(s, tx, ty) (3): P = 401 (the paper's 227-D vector carries the pose as axis-angle).
"""

from __future__ import annotations

from typing import Any

from mocagen.errors import require
from mocagen.train.backbone import build_backbone
from mocagen.train.rotations_torch import matrix_to_rot6d, rot6d_to_matrix

torch: Any = require("torch", "train", "the DenseRaC trainer")
nn: Any = torch.nn

NUM_JOINTS = 58
NUM_BETAS = 50
# Mean root rotation in camera axes: body upright, facing the camera (world Y up -> camera y down).
_FACING_CAMERA = ((1.0, 0.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, -1.0))


class Regressor(nn.Module):
    def __init__(self, feature_dim: int, iterations: int = 3, hidden: int = 1024, dropout: float = 0.5,
                 mean_scale: float = 0.9) -> None:  # fmt: skip
        super().__init__()
        self.iterations = iterations
        P = NUM_JOINTS * 6 + NUM_BETAS + 3
        self.fc1 = nn.Linear(feature_dim + P, hidden)
        self.fc2 = nn.Linear(hidden, hidden)
        self.dec = nn.Linear(hidden, P)
        self.drop = nn.Dropout(dropout)
        nn.init.xavier_uniform_(self.dec.weight, gain=0.01)
        nn.init.zeros_(self.dec.bias)
        rot = torch.eye(3).expand(NUM_JOINTS, 3, 3).clone()
        rot[0] = torch.tensor(_FACING_CAMERA)
        mean = torch.cat([matrix_to_rot6d(rot).reshape(-1), torch.zeros(NUM_BETAS), torch.tensor([mean_scale, 0.0, 0.0])])
        self.register_buffer("mean_params", mean)

    def forward(self, feat: Any) -> Any:
        params = self.mean_params.expand(feat.shape[0], -1)
        for _ in range(self.iterations):
            x = self.drop(torch.relu(self.fc1(torch.cat([feat, params], 1))))
            x = self.drop(torch.relu(self.fc2(x)))
            params = params + self.dec(x)
        return params


ENCODINGS = ("iuv", "onehot")


def encode_iuv(image: Any, encoding: str) -> Any:
    """(B, 3, H, W) network input (I/24, U, V) -> the backbone's input.

    ``iuv``: as is (3 channels; what an ImageNet-pretrained ResNet's first layer takes).
    ``onehot``: 29 channels, the 25 part indicators (background + 24 parts), U, V and the
    pixel's normalised x, y in [-1, 1] (CoordConv, Liu et al. 2018). The same information,
    but a part is one channel instead of one of 25 grey levels, and where a feature sits
    is an input value rather than something the convolutions must infer from borders.
    """
    if encoding == "iuv":
        return image
    B, _, H, W = image.shape
    parts = torch.round(image[:, 0] * 24.0).long().clamp(0, 24)
    onehot = torch.nn.functional.one_hot(parts, 25).permute(0, 3, 1, 2).to(image.dtype)
    ys = torch.linspace(-1.0, 1.0, H, device=image.device, dtype=image.dtype)
    xs = torch.linspace(-1.0, 1.0, W, device=image.device, dtype=image.dtype)
    grid = torch.stack(torch.meshgrid(xs, ys, indexing="xy"), 0).expand(B, 2, H, W)
    return torch.cat([onehot, image[:, 1:], grid], 1)


def encoded_channels(encoding: str) -> int:
    return 3 if encoding == "iuv" else 29


class DenseRaC(nn.Module):
    """``forward(image (B, 3, H, W))`` -> dict rotmat (B, 58, 3, 3), beta (B, 50), cam (B, 3)."""

    def __init__(self, backbone: str = "resnet50", iterations: int = 3, hidden: int = 1024,
                 encoding: str = "iuv", dropout: float = 0.5) -> None:  # fmt: skip
        super().__init__()
        if encoding not in ENCODINGS:
            raise ValueError(f"model.encoding: expected one of {ENCODINGS}, found {encoding!r}")
        self.backbone_name = backbone
        self.encoding = encoding
        self.backbone = build_backbone(backbone, encoded_channels(encoding))
        self.regressor = Regressor(self.backbone.feature_dim, iterations, hidden, dropout)

    def forward(self, image: Any) -> dict[str, Any]:
        p = self.regressor(self.backbone(encode_iuv(image, self.encoding)))
        B = p.shape[0]
        rot = rot6d_to_matrix(p[:, : NUM_JOINTS * 6].reshape(B, NUM_JOINTS, 6))
        beta = p[:, NUM_JOINTS * 6 : NUM_JOINTS * 6 + NUM_BETAS]
        return {"rotmat": rot, "beta": beta, "cam": p[:, -3:]}


class Discriminators(nn.Module):
    """Pose prior on the 57 non-root local rotations (2 FC of 512) and shape prior (2 FC of 64).

    ``forward(rotmat (B, 58, 3, 3), beta (B, 50))`` -> (pose score (B,), shape score (B,)).
    """

    def __init__(self, pose_hidden: int = 512, shape_hidden: int = 64) -> None:
        super().__init__()
        self.pose = nn.Sequential(nn.Linear((NUM_JOINTS - 1) * 9, pose_hidden), nn.LeakyReLU(0.2),
                                  nn.Linear(pose_hidden, pose_hidden), nn.LeakyReLU(0.2), nn.Linear(pose_hidden, 1))
        self.shape = nn.Sequential(nn.Linear(NUM_BETAS, shape_hidden), nn.LeakyReLU(0.2),
                                   nn.Linear(shape_hidden, shape_hidden), nn.LeakyReLU(0.2), nn.Linear(shape_hidden, 1))  # fmt: skip

    def forward(self, rotmat: Any, beta: Any) -> tuple[Any, Any]:
        B = rotmat.shape[0]
        return self.pose(rotmat[:, 1:].reshape(B, -1))[:, 0], self.shape(beta)[:, 0]
