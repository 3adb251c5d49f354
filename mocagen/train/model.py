"""The DenseRaC network: backbone -> feature (+ the per-part statistics of
:func:`part_stats` when ``model.part_stats``) -> iterative regressor, plus the
discriminators of the adversarial prior (HMR's: per joint, whole pose, shape).

Regressor (HMR-style): the concatenation [feature, current parameters] goes through
FC(1024) - ReLU - dropout - FC(1024) - ReLU - dropout - FC(P); the output is added to the
parameters; the same weights are applied ``iterations`` times starting from the mean
parameters. Parameters: pose as 58 rotations in 6-D form (348), beta (50), camera
(s, tx, ty) (3): P = 401 (the paper's 227-D vector carries the pose as axis-angle).
With ``model.pose_reader`` stats or mean, a second pose reader of the part statistics alone
gives the joint rotations at evaluation (see DenseRaC.__init__).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from mocagen.errors import require
from mocagen.train.backbone import build_backbone
from mocagen.train.rotations_torch import chordal_mean, matrix_to_rot6d, rot6d_to_matrix

if TYPE_CHECKING:
    from mocagen.train.config import ModelConfig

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
POSE_READERS = ("regressor", "stats", "mean")  # where evaluation's joint rotations come from (model.pose_reader)


def part_labels(image: Any) -> Any:
    """(B, 3, H, W) network input (I/24, U, V) -> (B, H, W) int64 part labels 0..24."""
    return torch.round(image[:, 0] * 24.0).long().clamp(0, 24)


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
    parts = part_labels(image)
    onehot = torch.nn.functional.one_hot(parts, 25).permute(0, 3, 1, 2).to(image.dtype)
    ys = torch.linspace(-1.0, 1.0, H, device=image.device, dtype=image.dtype)
    xs = torch.linspace(-1.0, 1.0, W, device=image.device, dtype=image.dtype)
    grid = torch.stack(torch.meshgrid(xs, ys, indexing="xy"), 0).expand(B, 2, H, W)
    return torch.cat([onehot, image[:, 1:], grid], 1)


def encoded_channels(encoding: str) -> int:
    return 3 if encoding == "iuv" else 29


PART_STATS = 12  # per part: present, area, mean x, y, mean U, V, Jacobian d(x, y)/d(U, V) (4), spread of x, y (2)
QUADRATIC_STATS = 10  # per part: d(x, y)/d(U, V) (4) and the second-order terms U^2, U V, V^2 (6) of a quadratic fit
STATS_FITS = ("affine", "quadratic")  # model.stats_fit
# quadratic_stats' 6 terms dU^(d-k) dV^k (d <= 2) and, for each pair of them, the index of their
# product among the 15 moments dU^(d-k) dV^k (d <= 4), both in order of (d, k)
_TERMS = [(d - k, k) for d in range(3) for k in range(d + 1)]
_MOMENTS = [(d - k, k) for d in range(5) for k in range(d + 1)]
_GRAM_INDEX = [_MOMENTS.index((a + c, b + e)) for a, b in _TERMS for c, e in _TERMS]


def _part_pixels(image: Any) -> tuple[Any, Any, Any, Any, Any]:
    """(B, 3, H, W) network input -> per pixel, each (B, H W) in float32: part label, x, y in
    [-1, 1], U, V."""
    B, _, H, W = image.shape
    x = image.float()
    ys = torch.linspace(-1.0, 1.0, H, device=image.device).view(H, 1).expand(H, W).reshape(-1).expand(B, -1)
    xs = torch.linspace(-1.0, 1.0, W, device=image.device).view(1, W).expand(H, W).reshape(-1).expand(B, -1)
    return part_labels(x).reshape(B, -1), xs, ys, x[:, 1].reshape(B, -1), x[:, 2].reshape(B, -1)


def part_stats(image: Any, min_pixels: float = 4.0, ridge: float = 1e-3) -> Any:
    """(B, 3, H, W) network input (I/24, U, V) -> (B, 24 * PART_STATS) per-part statistics.

    For each DensePose part, the least-squares affine map from its pixels' surface coordinates
    (U, V) to their image position (x, y in [-1, 1]): its 2 x 2 Jacobian is how many image units
    one unit of the part's surface chart spans, along and across the part. Body shape is the
    ratio of a part's girth to its length and to other parts' sizes; at 128 px a shape
    component moves the silhouette by a fraction of a pixel, and each Jacobian entry is fitted
    over all of the part's pixels, so it resolves that where a convolution over a few
    pixels does not (measured: docs/results.md, "CPU proof settings: probes"). Plus the part's visible area, centroid,
    mean (U, V) (which side of it is seen) and the spread of x and y. Parts with fewer than
    ``min_pixels`` pixels give zeros and present = 0. No weights: a fixed function of the
    input, computed in the model so evaluation, ``match`` and real DensePose output get it
    the same way.
    """
    B, _, H, W = image.shape
    parts, xs, ys, u, v = _part_pixels(image)
    per_pixel = torch.stack([torch.ones_like(u), xs, ys, u, v, u * u, v * v, u * v,
                             xs * u, xs * v, ys * u, ys * v, xs * xs, ys * ys], 1)  # fmt: skip
    # one scatter of the 14 per-pixel moments into 25 label bins (no (B, 25, H, W) one-hot)
    sums = torch.zeros(B, 14, 25, device=image.device).scatter_add_(2, parts[:, None].expand(-1, 14, -1), per_pixel)
    n = sums[:, 0, 1:]
    mom = sums[:, 1:, 1:] / n.clamp(min=1.0)[:, None]
    mx, my, mu, mv, muu, mvv, muv, mxu, mxv, myu, myv, mxx, myy = mom.unbind(1)
    cuu = muu - mu * mu + ridge
    cvv = mvv - mv * mv + ridge
    cuv = muv - mu * mv
    cxu, cxv, cyu, cyv = mxu - mx * mu, mxv - mx * mv, myu - my * mu, myv - my * mv
    sxx = (mxx - mx * mx).clamp(min=0.0).sqrt()
    syy = (myy - my * my).clamp(min=0.0).sqrt()
    det = cuu * cvv - cuv * cuv
    # J = C_(x,y),(u,v) @ C_(u,v),(u,v)^-1, the 2 x 2 inverse written out
    j = torch.stack([(cxu * cvv - cxv * cuv) / det, (cxv * cuu - cxu * cuv) / det,
                     (cyu * cvv - cyv * cuv) / det, (cyv * cuu - cyu * cuv) / det], -1).clamp(-4.0, 4.0)  # fmt: skip
    present = (n >= min_pixels).float()
    area = n / float(H * W) * 24.0
    feats = torch.cat([torch.stack([present, area, mx, my, mu, mv], -1), j, torch.stack([sxx, syy], -1)], -1)
    return (feats * present[..., None]).reshape(B, 24 * PART_STATS).to(image.dtype)


def quadratic_stats(image: Any, min_pixels: float = 8.0, ridge: float = 1e-4) -> Any:
    """(B, 3, H, W) network input (I/24, U, V) -> (B, 24 * QUADRATIC_STATS): for each part the
    least-squares quadratic map from its pixels' centred surface coordinates (dU, dV) to their
    centred image position (dx, dy), without its constant: the two outputs' coefficients of
    dU, dV, dU^2, dU dV, dV^2, interleaved (x, y).

    The affine fit of :func:`part_stats` says how a part's chart lies in the image; the
    second-order terms say how it bends there. Across a limb, V runs around the cylinder, and
    its image position is a sine of V whose phase is the limb's roll; along a foreshortened
    limb, U's spacing changes with depth. Both are what a joint's twist and bend show in a
    128-pixel crop (measured: docs/results.md, "Second-order terms in the part statistics").
    Parts with fewer than ``min_pixels`` pixels give zeros; the ridge keeps a part whose pixels
    share one U or V solvable. Float32 outside autocast (the 6 x 6 solves).
    """
    B = image.shape[0]
    with torch.autocast(image.device.type, enabled=False):
        parts, xs, ys, u, v = _part_pixels(image)

        def per_part(channels: Any) -> Any:  # (B, C, H W) -> (B, C, 25) sums over each label's pixels
            out = torch.zeros(B, channels.shape[1], 25, device=image.device)
            return out.scatter_add_(2, parts[:, None].expand(-1, channels.shape[1], -1), channels)

        first = per_part(torch.stack([torch.ones_like(u), u, v, xs, ys], 1))
        n = first[:, 0].clamp(min=1.0)
        du, dv, dx, dy = (c - torch.gather(first[:, k] / n, 1, parts) for k, c in enumerate((u, v, xs, ys), 1))
        mono = torch.stack([du**a * dv**b for a, b in _TERMS], 1)  # 1, dU, dV, dU^2, dU dV, dV^2
        # the Gram matrix of those 6 terms from the 15 distinct moments dU^a dV^b, a + b <= 4
        moments = per_part(torch.stack([du**a * dv**b for a, b in _MOMENTS], 1)) / n[:, None]
        gram = moments[:, _GRAM_INDEX].permute(0, 2, 1).reshape(B, 25, 6, 6)[:, 1:]
        gram = gram + ridge * torch.eye(6, device=image.device)
        rhs = torch.stack([per_part(mono * dx[:, None]), per_part(mono * dy[:, None])], -1) / n[:, None, :, None]
        coef = torch.linalg.solve(gram, rhs.permute(0, 2, 1, 3)[:, 1:])  # (B, 24, 6, 2)
        present = (first[:, 0, 1:] >= min_pixels).float()
        feats = coef[:, :, 1:].reshape(B, 24, QUADRATIC_STATS).clamp(-20.0, 20.0) * present[..., None]
    return feats.reshape(B, 24 * QUADRATIC_STATS).to(image.dtype)


def stats_features(image: Any, fit: str = "affine") -> Any:
    """The part statistics the model reads: :func:`part_stats`, and with ``fit`` quadratic
    :func:`quadratic_stats` after them."""
    stats = part_stats(image)
    return stats if fit == "affine" else torch.cat([stats, quadratic_stats(image)], 1)


def stats_dim(fit: str = "affine") -> int:
    return 24 * (PART_STATS + (QUADRATIC_STATS if fit == "quadratic" else 0))


class DenseRaC(nn.Module):
    """``forward(image (B, 3, H, W))`` -> dict rotmat (B, 58, 3, 3), beta (B, 50), cam (B, 3);
    with ``pose_reader`` stats or mean also rotmat_stats_heads (B, K, 58, 3, 3), each of the
    second reader's ``stats_readers`` MLPs', and rotmat_stats (B, 58, 3, 3), the second reader's
    (their chordal mean; with K > 1 in eval mode only, as training's loss reads each MLP's)."""

    def __init__(self, backbone: str = "resnet50", iterations: int = 3, hidden: int = 1024,
                 encoding: str = "iuv", dropout: float = 0.5, part_stats: bool = False,
                 pose_reader: str = "regressor", stats_readers: int = 1, stats_fit: str = "affine") -> None:  # fmt: skip
        super().__init__()
        if stats_fit not in STATS_FITS:
            raise ValueError(f"model.stats_fit: expected one of {STATS_FITS}, found {stats_fit!r}")
        if pose_reader not in POSE_READERS:
            raise ValueError(f"model.pose_reader: expected one of {POSE_READERS}, found {pose_reader!r}")
        if pose_reader != "regressor" and not part_stats:
            raise ValueError(f"model.pose_reader: {pose_reader} needs model.part_stats: true")
        if stats_readers < 1 or (stats_readers > 1 and pose_reader == "regressor"):
            raise ValueError(f"model.stats_readers: {stats_readers} needs 1, or model.pose_reader stats or mean")
        if encoding not in ENCODINGS:
            raise ValueError(f"model.encoding: expected one of {ENCODINGS}, found {encoding!r}")
        self.backbone_name = backbone
        self.encoding = encoding
        self.backbone = build_backbone(backbone, encoded_channels(encoding))
        dim = self.backbone.feature_dim
        # part_stats: the per-part statistics of :func:`part_stats`, standardised and through
        # 2 FC of 512, joined to the backbone's feature and read by a linear shape head of their
        # own whose output is added to the regressor's beta (zero at the start): a path from the
        # statistics to beta that the pose's share of the regressor's gradient does not dilute
        self.stats_fit = stats_fit
        self.stats: Any = None
        self.shape_head: Any = None
        if part_stats:
            n = stats_dim(stats_fit)
            self.stats = nn.Sequential(nn.BatchNorm1d(n, affine=False), nn.Linear(n, 512), nn.ReLU(),
                                       nn.Linear(512, 512), nn.ReLU())  # fmt: skip
            self.shape_head = nn.Linear(512, NUM_BETAS)
            nn.init.zeros_(self.shape_head.weight)
            nn.init.zeros_(self.shape_head.bias)
            dim += 512
        self.regressor = Regressor(dim, iterations, hidden, dropout)
        # pose_reader stats | mean: a second pose reader, from the standardised part statistics
        # alone (its own 2 FC of 512, no image features), trained beside the regressor
        # (``rotmat_stats``, its own L_rgr rotation term). In eval mode every rotation but the
        # root's is that reader's (stats) or the chordal mean of the two readers' (mean). On
        # held-out clips of the training sources and on motion sources it never saw, it reads
        # the joints better than the regressor (docs/training.md, "Why these settings")
        # stats_readers K > 1: K such MLPs from their own initial weights, each with its own
        # rotation term, averaged (chordal mean): on held-out clips and unseen sources the mean
        # of several reads the joints better than any one (docs/results.md). K = 1 keeps the
        # single Sequential, so its checkpoints keep their parameter names.
        self.pose_reader = pose_reader
        self.stats_pose: Any = None
        if pose_reader != "regressor":
            heads = [self._stats_head(stats_dim(stats_fit)) for _ in range(stats_readers)]
            self.stats_pose = heads[0] if stats_readers == 1 else nn.ModuleList(heads)

    @staticmethod
    def _stats_head(n: int) -> Any:
        head = nn.Sequential(nn.Linear(n, 512), nn.ReLU(), nn.Linear(512, 512), nn.ReLU(),
                             nn.Linear(512, NUM_JOINTS * 6))  # fmt: skip
        nn.init.zeros_(head[-1].weight)
        nn.init.zeros_(head[-1].bias)
        return head

    @classmethod
    def from_config(cls, m: ModelConfig) -> DenseRaC:
        """The network a config's ``model`` section describes (the trainer's and predict's)."""
        return cls(m.backbone, m.iterations, m.hidden, m.encoding, m.dropout, m.part_stats, m.pose_reader,
                   m.stats_readers, m.stats_fit)

    def forward(self, image: Any) -> dict[str, Any]:
        feat = self.backbone(encode_iuv(image, self.encoding))
        stats = normed = None
        if self.stats is not None:
            normed = self.stats[0](stats_features(image, self.stats_fit).to(feat.dtype))
            stats = self.stats[1:](normed)
            feat = torch.cat([feat, stats], 1)
        p = self.regressor(feat)
        B = p.shape[0]
        rot = rot6d_to_matrix(p[:, : NUM_JOINTS * 6].reshape(B, NUM_JOINTS, 6))
        beta = p[:, NUM_JOINTS * 6 : NUM_JOINTS * 6 + NUM_BETAS]
        if stats is not None:
            beta = beta + self.shape_head(stats)
        out = {"rotmat": rot, "beta": beta, "cam": p[:, -3:]}
        if self.stats_pose is not None:
            mean = self.regressor.mean_params[: NUM_JOINTS * 6]
            heads = self.stats_pose if isinstance(self.stats_pose, nn.ModuleList) else [self.stats_pose]
            each = torch.stack([rot6d_to_matrix((mean + h(normed)).reshape(B, NUM_JOINTS, 6)) for h in heads], 1)
            out["rotmat_stats_heads"] = each
            if len(heads) == 1:
                out["rotmat_stats"] = each[:, 0]
            elif not self.training:  # the loss reads each MLP's own rotations: no average while training
                out["rotmat_stats"] = _chordal_mean_float32(*each.unbind(1))
            if not self.training:
                second = out["rotmat_stats"]
                if self.pose_reader == "stats":
                    out["rotmat"] = torch.cat([rot[:, :1], second[:, 1:]], 1)
                elif self.pose_reader == "mean":
                    out["rotmat"] = torch.cat([rot[:, :1], _chordal_mean_float32(rot[:, 1:], second[:, 1:])], 1)
        return out


def _chordal_mean_float32(*rots: Any) -> Any:
    """:func:`chordal_mean` outside autocast (an SVD and a det: float32 only), in the inputs' dtype."""
    with torch.autocast(rots[0].device.type, enabled=False):
        return chordal_mean(*(r.float() for r in rots)).to(rots[0].dtype)


class Discriminators(nn.Module):
    """The adversarial prior, HMR's (Kanazawa et al. 2018): each of the 57 non-root local
    rotations through a shared embedding (9 -> 32 -> 32, 1 x 1 convolutions in HMR) and one
    linear score per joint; the whole pose from those embeddings (2 FC of 512); the shape
    (2 FC of 64). A per-joint score holds every joint to the rotations it takes in the data,
    fingers and twists included, which the whole-pose score alone leaves loose.

    ``forward(rotmat (B, 58, 3, 3), beta (B, 50))`` -> (per-joint scores (B, 57), pose score
    (B,), shape score (B,)); the LSGAN losses average each.
    """

    def __init__(self, pose_hidden: int = 512, shape_hidden: int = 64, embed: int = 32) -> None:
        super().__init__()
        J = NUM_JOINTS - 1
        self.embed = nn.Sequential(nn.Linear(9, embed), nn.LeakyReLU(0.2), nn.Linear(embed, embed), nn.LeakyReLU(0.2))
        self.joint_w = nn.Parameter(torch.randn(J, embed) / embed**0.5)
        self.joint_b = nn.Parameter(torch.zeros(J))
        self.pose = nn.Sequential(nn.Linear(J * embed, pose_hidden), nn.LeakyReLU(0.2),
                                  nn.Linear(pose_hidden, pose_hidden), nn.LeakyReLU(0.2), nn.Linear(pose_hidden, 1))
        self.shape = nn.Sequential(nn.Linear(NUM_BETAS, shape_hidden), nn.LeakyReLU(0.2),
                                   nn.Linear(shape_hidden, shape_hidden), nn.LeakyReLU(0.2), nn.Linear(shape_hidden, 1))  # fmt: skip

    def forward(self, rotmat: Any, beta: Any) -> tuple[Any, Any, Any]:
        B = rotmat.shape[0]
        e = self.embed(rotmat[:, 1:].reshape(B, NUM_JOINTS - 1, 9))  # (B, 57, embed)
        joints = (e * self.joint_w).sum(-1) + self.joint_b
        return joints, self.pose(e.reshape(B, -1))[:, 0], self.shape(beta)[:, 0]
