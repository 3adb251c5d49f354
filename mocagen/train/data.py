"""PyTorch Dataset over :mod:`mocagen.shards.reader` with the paper's augmentations.

Targets are expressed in the camera frame: the root rotation becomes ``R @ R_root``
(so the model regresses the body's orientation relative to the camera), 3-D joints are
pelvis-relative camera coordinates, and the weak-perspective camera ``(s, tx, ty)``
maps them to normalised crop coordinates ``x = 2 u / W - 1`` (schema v1).

Augmentations (all applied consistently to the image and every target):

* scale ``a``, in-plane rotation ``R`` by an angle drawn from [-rotate, rotate] degrees
  (``augment.rotate``, default off) and translation ``d`` in normalised coordinates:
  ``x' = a R x + d``, one nearest-neighbour warp of the image; ``s' = a s``, ``t' = a R t + d``;
  3-D joints and the root rotation turn about the camera's optical axis by the same angle
  (the crop's axes are the camera's: x right, y down), the other joints' rotations stay;
* horizontal reflection ``u -> W - 1 - u``: part labels through ``template.part_flip``,
  U, V through mocagen.body.atlas.flip_iuv and ``template.uv_flip`` (per-part axis flips), 2-D/3-D joints through
  ``template.joint_flip`` (3-D x negated), pose permuted with y, z axis-angle components
  negated, dense correspondences through ``template.vertex_flip``, ``tx' = -tx - 2 / W``;
  beta through :func:`shape_flip_signs` (each principal component of a mirror-symmetric
  shape space is either symmetric, kept, or antisymmetric, negated; the real template has
  both kinds);
* a random blacked-out rectangle (occlusion); correspondences under it are dropped;
* DensePose-like corruption of the IUV input (``augment.densepose``, :mod:`mocagen.train.corrupt`),
  last, on the image alone: the targets, the part masks L_msk compares (``gt_parts``) and the
  dense correspondences stay those of the clean frame;
* the crop of ``mocagen predict`` (``augment.recrop``), after all of these: a scale and shift
  that put the *visible* person's pixel box at the crop centre, its longer side ``PERSON_SHARE``
  of the crop, as predict crops a DensePose estimate. A person cut by a box or hidden by an
  object fills the crop then, as in predict's crops (without it, a body truncated at the hips
  and cropped this way is read far worse than the mean pose: docs/results.md).

A dataset made with ``corrupt`` (``mocagen evaluate --corrupt densepose``) corrupts every frame
with the given parameters from a generator seeded by ``(corrupt_seed, index)`` alone: the same
corrupted frames whatever the checkpoint, its seed or the epoch.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from mocagen.body.atlas import flip_iuv
from mocagen.body.template import Template
from mocagen.errors import MocagenError, first_line, require, sigint_held
from mocagen.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle
from mocagen.shards.reader import SplitReader
from mocagen.train.corrupt import CorruptionParams, corrupt_iuv
from mocagen.train.densepose_io import PERSON_SHARE, person_box

torch: Any = require("torch", "train", "the DenseRaC trainer")

PELVIS = 1
NUM_LABELS = 25  # background + 24 DensePose parts
_FIELDS = ("iuv", "pose", "shape", "joints3d_cam", "joints2d", "joints_vis", "R", "weak_persp")


@dataclass
class AugmentConfig:
    """Augmentation settings (config section ``augment``).

    Attributes:
        enabled: master switch (off for evaluation).
        flip_prob: probability of a horizontal reflection.
        scale: scale factor drawn from [1 - scale, 1 + scale].
        translate: shift drawn from [-translate, translate] in normalised coordinates (2 = image width).
        occlusion_prob: probability of a blacked-out rectangle.
        occlusion_max: its largest side as a fraction of the image side (smallest 0.1).
        rotate: largest in-plane rotation, degrees; the angle is drawn uniformly from
            [-rotate, rotate] (0: none, and no draw, so the other draws stay as they are).
        densepose: DensePose-like corruption of the input: false (off), true (every frame) or
            the probability that a frame is corrupted.
        densepose_params: the corruption's parameters (:class:`CorruptionParams`; default the
            calibrated ones, docs/predict.md).
        recrop: the probability that a frame is cropped last as ``mocagen predict`` crops, on
            the visible person's box.
    """

    enabled: bool = True
    flip_prob: float = 0.5
    scale: float = 0.1
    translate: float = 0.1
    occlusion_prob: float = 0.3
    occlusion_max: float = 0.4
    rotate: float = 0.0
    densepose: bool | float = False
    densepose_params: CorruptionParams = field(default_factory=CorruptionParams)
    recrop: float = 0.0

    @property
    def densepose_prob(self) -> float:
        """The probability that a frame is corrupted (``densepose`` as a number)."""
        return float(self.densepose) if not isinstance(self.densepose, bool) else (1.0 if self.densepose else 0.0)

    def check(self) -> str | None:
        """The first bad value as 'augment.KEY: expected ..., found ...', or None."""
        p = self.densepose
        if not isinstance(p, bool) and not (isinstance(p, (int, float)) and 0.0 <= p <= 1.0):
            return f"augment.densepose: expected true, false or a probability in [0, 1], found {p!r}"
        r = self.recrop
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not 0.0 <= r <= 1.0:
            return f"augment.recrop: expected a probability in [0, 1], found {r!r}"
        return self.densepose_params.check("augment.densepose_params")


def flip_pose(theta: np.ndarray, joint_flip: np.ndarray) -> np.ndarray:
    """Mirror pose (58, 3): permute left/right, negate the y and z axis-angle components."""
    return theta[joint_flip] * np.array([1.0, -1.0, -1.0], dtype=theta.dtype)


def shape_flip_signs(template: Template) -> np.ndarray:
    """(B,) +1 / -1: how each shape component transforms under the mirror x -> -x.

    ``sign_k = <d_k, mirror(d_k)> / <d_k, d_k>`` rounded, with ``mirror(d)[v] = M d[vertex_flip[v]]``,
    ``M = diag(-1, 1, 1)``; components neither symmetric nor antisymmetric (|sign| < 0.5) keep +1.
    """
    d = np.asarray(template.shape_dirs, np.float64)
    mirror = d[:, np.asarray(template.vertex_flip)] * np.array([-1.0, 1.0, 1.0])
    c = (d * mirror).sum((1, 2)) / np.maximum((d * d).sum((1, 2)), 1e-30)
    return np.where(c < -0.5, -1.0, 1.0)


def camera_pose(pose: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Pose (58, 3) with the root rotation expressed in camera axes (R @ R_root)."""
    out = pose.astype(np.float64).copy()
    out[0] = matrix_to_axis_angle(R.astype(np.float64) @ axis_angle_to_matrix(out[0]))
    return out


_BLOCK_INDEX: dict[tuple[int, int, int], np.ndarray] = {}


def _block_index(H: int, W: int, res: int) -> np.ndarray:
    """(H * W,) intp: the render pixel (row-major on the res x res grid) each image pixel averages into."""
    key = (H, W, res)
    if key not in _BLOCK_INDEX:
        rows, cols = np.arange(H) // (H // res), np.arange(W) // (W // res)
        _BLOCK_INDEX[key] = (rows[:, None] * res + cols[None, :]).astype(np.intp).reshape(-1)
    return _BLOCK_INDEX[key]


def part_masks(labels: np.ndarray, res: int) -> np.ndarray:
    """Part labels (H, W) -> (25, res, res) float32 fractions of each block (sum 1 per pixel).

    When ``res`` divides H and W: one ``np.bincount`` of ``label * res^2 + block`` (no one-hot);
    otherwise exact area weights of each image pixel in each (fractional) block, per axis.
    Labels above 24 count as nothing.
    """
    H, W = labels.shape
    if H % res == 0 and W % res == 0:
        n = res * res
        key = labels.reshape(-1).astype(np.intp) * n + _block_index(H, W, res)
        counts = np.bincount(key, minlength=NUM_LABELS * n)[: NUM_LABELS * n]
        return (counts * (1.0 / ((H // res) * (W // res)))).astype(np.float32).reshape(NUM_LABELS, res, res)
    onehot = labels[None] == np.arange(NUM_LABELS, dtype=labels.dtype)[:, None, None]
    out = np.einsum("ih,phw,jw->pij", _area_weights(H, res), onehot.astype(np.float32), _area_weights(W, res))
    return np.ascontiguousarray(out, dtype=np.float32)


def _area_weights(n: int, res: int) -> np.ndarray:
    """(res, n) float32: share of pixel [x, x + 1) in block [i n / res, (i + 1) n / res), rows sum to 1."""
    edges = np.arange(res + 1) * (n / res)
    x = np.arange(n)
    overlap = np.minimum(edges[1:, None], x[None] + 1) - np.maximum(edges[:-1, None], x[None])
    return (overlap.clip(0) * (res / n)).astype(np.float32)


def network_image(iuv: np.ndarray, input_res: int) -> np.ndarray:
    """(H, W, 3) uint8 IUV -> (3, r, r) float32 network input (I / 24, U, V), resized with nearest
    neighbour (shard frames and ``mocagen predict``'s crops alike)."""
    img = cv2.resize(iuv, (input_res, input_res), interpolation=cv2.INTER_NEAREST)
    return img.astype(np.float32).transpose(2, 0, 1) * np.array([1 / 24, 1 / 255, 1 / 255], np.float32)[:, None, None]


class ShardDataset:
    """``torch.utils.data.Dataset`` over one split: item -> dict of tensors (see ``__getitem__``).

    Args:
        split: a reader SplitReader (``open_dataset(DIR)["train"]``).
        template: the body template the shards were rendered with (faces and flip tables).
        input_res: side of the network input (IUV resized with nearest neighbour).
        render_res: side of the part masks L_msk compares (the soft renderer's grid).
        num_correspondences: dense (face, barycentric) samples per item (0 when the shard
            has no face_id channel).
        augment: augmentation settings; ``seed`` makes the draws reproducible per index.
        corrupt: when given, every frame's IUV is corrupted with these parameters, drawn from
            ``np.random.default_rng([corrupt_seed, index])`` (fixed test-time corruption).
    """

    def __init__(self, split: SplitReader, template: Template, input_res: int = 224, render_res: int = 56,
                 num_correspondences: int = 256, augment: AugmentConfig | None = None, seed: int = 0,
                 corrupt: CorruptionParams | None = None, corrupt_seed: int = 0) -> None:  # fmt: skip
        self.split = split
        self.faces = np.asarray(template.faces, dtype=np.int64)
        self.part_flip = np.asarray(template.part_flip, dtype=np.uint8)
        self.uv_flip = np.asarray(template.uv_flip, dtype=np.float64)
        self.joint_flip = np.asarray(template.joint_flip, dtype=np.int64)
        self.vertex_flip = np.asarray(template.vertex_flip, dtype=np.int64)
        self.beta_flip = shape_flip_signs(template)
        self.input_res, self.render_res = input_res, render_res
        self.has_dense = "face_id" in split.fields and "barycentric" in split.fields
        self.num_corr = num_correspondences if self.has_dense else 0
        self.augment = augment or AugmentConfig(enabled=False)
        self.seed = seed
        self.corrupt, self.corrupt_seed = corrupt, int(corrupt_seed)
        self.epoch = 0

    def __len__(self) -> int:
        return len(self.split)

    def _rng(self, index: int, stream: int) -> np.random.Generator:
        """Draws of one item: stream 0 picks correspondences, 1 the augmentation, 2 the corruption."""
        return np.random.default_rng([self.seed, self.epoch, index, stream])

    @property
    def fields(self) -> tuple[str, ...]:
        """Shard fields one item reads."""
        return _FIELDS + (("face_id", "barycentric") if self.has_dense else ())

    def raw(self, index: int, frame: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
        """Unaugmented targets in pixels: see :meth:`__getitem__` for the fields. ``frame``: the
        shard fields of ``index`` when already read (:meth:`__getitems__` reads a batch at once)."""
        f = self.split.read(index, self.fields) if frame is None else frame
        H, W = f["iuv"].shape[:2]
        s = {
            "iuv": f["iuv"], "pose": camera_pose(f["pose"], f["R"]), "beta": f["shape"].astype(np.float64),
            "joints3d": (f["joints3d_cam"] - f["joints3d_cam"][PELVIS]).astype(np.float64),
            "joints2d": f["joints2d"].astype(np.float64), "vis": f["joints_vis"].astype(np.float64),
            "cam": f["weak_persp"].astype(np.float64), "size": np.array([W, H], np.float64),
        }  # fmt: skip
        rng = self._rng(index, 0)
        if self.num_corr:
            ys, xs = np.nonzero(f["face_id"] >= 0)
            n = min(self.num_corr, len(ys))
            pick = rng.choice(len(ys), size=n, replace=False) if n else np.zeros(0, int)
            tri = np.zeros((self.num_corr, 3), np.int64)
            bary = np.zeros((self.num_corr, 3))
            px = np.zeros((self.num_corr, 2))
            wt = np.zeros(self.num_corr)
            tri[:n] = self.faces[f["face_id"][ys[pick], xs[pick]]]
            bary[:n] = f["barycentric"][ys[pick], xs[pick]]
            px[:n] = np.stack([xs[pick], ys[pick]], 1)
            wt[:n] = 1.0
            s.update(corr_tri=tri, corr_bary=bary, corr_px=px, corr_w=wt)
        return s

    def apply_affine(self, s: dict[str, np.ndarray], a: float, d: np.ndarray, angle_deg: float = 0.0) -> None:
        """x' = a R x + d in normalised coordinates, R the in-plane rotation by ``angle_deg``
        (x towards y: clockwise on screen), in place."""
        W, H = s["size"]
        size = np.array([W, H])
        c, sn = np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))
        rot = np.array([[c, -sn], [sn, c]])
        A = a * rot  # normalised coordinates: x' = A x + d
        # pixels (x = 2 u / size - 1 per axis): u' = P u + b, P = D A D^-1 with D = diag(size / 2), and
        # b = D (1 + d) - P size / 2; written so that with R = I every value is the plain scale-and-
        # shift's, bit for bit
        P = A * (size[:, None] / size[None, :])
        b = size / 2.0 * (1.0 - a + d) + (a * np.eye(2) - P) @ (size / 2.0)
        M = np.concatenate([P, b[:, None]], 1)
        for key in ("iuv", "labels"):  # labels: the clean part labels of a corrupted frame
            if key in s:
                s[key] = cv2.warpAffine(s[key], M, (int(W), int(H)), flags=cv2.INTER_NEAREST, borderValue=0)
        s["joints2d"] = s["joints2d"] @ P.T + b
        if "corr_px" in s:
            s["corr_px"] = s["corr_px"] @ P.T + b
        s["cam"] = np.concatenate([[a * s["cam"][0]], A @ s["cam"][1:] + d])
        if angle_deg:
            rz = np.eye(3)
            rz[:2, :2] = rot
            s["joints3d"] = s["joints3d"] @ rz.T
            s["pose"] = s["pose"].copy()
            s["pose"][0] = matrix_to_axis_angle(rz @ axis_angle_to_matrix(s["pose"][0]))

    def apply_recrop(self, s: dict[str, np.ndarray]) -> None:
        """``mocagen predict``'s crop of the visible person (``crop_person``), in place: the pixel box
        of the foreground centred (at pixel (W - 1) / 2), its longer side PERSON_SHARE of W."""
        if not (s["iuv"][..., 0] > 0).any():
            return
        W, H = (float(v) for v in s["size"])
        box = person_box(s["iuv"], int(W), PERSON_SHARE * W)  # predict's crop box, in this frame's pixels
        a, c = W / float(box[2] - box[0]), (box[:2] + box[2:]) / 2.0
        size = np.array([W, H])
        # x = 2 u / W - 1; the centre goes to u' = (W - 1) / 2, i.e. x' = -1 / W
        self.apply_affine(s, a, -1.0 / size - a * (2.0 * c / size - 1.0))

    def apply_flip(self, s: dict[str, np.ndarray]) -> None:
        """Horizontal reflection u -> W - 1 - u of image and targets, in place."""
        W = s["size"][0]
        s["iuv"] = flip_iuv(s["iuv"], self.uv_flip)  # parts through part_flip, U, V through the template's table
        jf = self.joint_flip
        s["pose"] = flip_pose(s["pose"], jf)
        s["beta"] = s["beta"] * self.beta_flip[: len(s["beta"])]
        s["joints3d"] = s["joints3d"][jf] * [-1.0, 1.0, 1.0]
        s["joints2d"] = s["joints2d"][jf] * [-1.0, 1.0] + [W - 1, 0.0]
        s["vis"] = s["vis"][jf]
        s["cam"] = s["cam"] * [1.0, -1.0, 1.0] - [0.0, 2.0 / W, 0.0]
        if "corr_px" in s:
            s["corr_px"] = s["corr_px"] * [-1.0, 1.0] + [W - 1, 0.0]
            s["corr_tri"] = self.vertex_flip[s["corr_tri"]]

    def apply_occlusion(self, s: dict[str, np.ndarray], rng: np.random.Generator) -> None:
        W, H = (int(v) for v in s["size"])
        w, h = (int(rng.uniform(0.1, self.augment.occlusion_max) * n) for n in (W, H))
        x0, y0 = int(rng.integers(0, W - w + 1)), int(rng.integers(0, H - h + 1))
        s["iuv"] = s["iuv"].copy()
        s["iuv"][y0 : y0 + h, x0 : x0 + w] = 0
        if "corr_px" in s:
            p = s["corr_px"]
            inside = (p[:, 0] >= x0 - 0.5) & (p[:, 0] < x0 + w - 0.5) & (p[:, 1] >= y0 - 0.5) & (p[:, 1] < y0 + h - 0.5)
            s["corr_w"] = s["corr_w"] * ~inside

    def augmented(self, index: int, flip: bool | None = None, frame: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
        """Raw targets after the augmentations drawn for ``index`` (``flip`` forces the reflection)."""
        s = self.raw(index, frame)
        rng = self._rng(index, 1)
        cfg = self.augment
        if cfg.enabled:
            a = 1.0 + rng.uniform(-cfg.scale, cfg.scale)
            d = rng.uniform(-cfg.translate, cfg.translate, size=2)
            angle = rng.uniform(-cfg.rotate, cfg.rotate) if cfg.rotate > 0 else 0.0
            self.apply_affine(s, a, d, angle)
        do_flip = (cfg.enabled and rng.random() < cfg.flip_prob) if flip is None else flip
        if do_flip:
            self.apply_flip(s)
        if cfg.enabled and rng.random() < cfg.occlusion_prob:
            self.apply_occlusion(s, rng)
        if self.corrupt is not None:
            self.apply_corruption(s, np.random.default_rng([self.corrupt_seed, index]), self.corrupt)
        elif cfg.enabled and cfg.densepose_prob > 0:
            r = self._rng(index, 2)
            if r.random() < cfg.densepose_prob:
                self.apply_corruption(s, r, cfg.densepose_params)
        if cfg.enabled and cfg.recrop > 0 and self._rng(index, 3).random() < cfg.recrop:
            self.apply_recrop(s)
        return s

    def apply_corruption(self, s: dict[str, np.ndarray], rng: np.random.Generator, params: CorruptionParams) -> None:
        """DensePose-like IUV input, in place; ``labels`` keeps the clean part labels (the masks' target)."""
        s["labels"] = s["iuv"][..., 0]
        s["iuv"] = corrupt_iuv(s["iuv"], rng, params)

    def to_tensors(self, s: dict[str, np.ndarray]) -> dict[str, Any]:
        """Network input and targets; pixel quantities become normalised coordinates."""
        W, H = s["size"]
        size = np.array([W, H])
        inside = ((s["joints2d"] >= -0.5) & (s["joints2d"] <= size - 0.5)).all(1)
        out = {
            "image": network_image(s["iuv"], self.input_res),
            "gt_parts": part_masks(s.get("labels", s["iuv"][..., 0]), self.render_res),
            "rotmat": axis_angle_to_matrix(s["pose"]), "pose": s["pose"], "beta": s["beta"], "cam": s["cam"],
            "joints3d": s["joints3d"], "joints2d": 2.0 * s["joints2d"] / size - 1.0, "vis": s["vis"] * inside,
            "has_smpl": np.ones(()), "has_3d": np.ones(()),
        }  # fmt: skip
        if "corr_px" in s:
            ok = ((s["corr_px"] >= 0) & (s["corr_px"] <= size - 1)).all(1)
            out.update(corr_tri=s["corr_tri"], corr_bary=s["corr_bary"], corr_xy=2.0 * s["corr_px"] / size - 1.0,
                       corr_w=s["corr_w"] * ok)  # fmt: skip
        return {k: torch.as_tensor(v if v.dtype.kind in "iub" and k != "vis" else np.asarray(v, np.float32))
                for k, v in out.items()}  # fmt: skip

    def __getitem__(self, index: int) -> dict[str, Any]:
        """Tensors: image (3, r, r) = (I/24, U, V); gt_parts (25, R, R); rotmat (58, 3, 3); pose (58, 3);
        beta (50,); cam (3,); joints3d (58, 3) m; joints2d (58, 2) normalised; vis (58,);
        has_smpl, has_3d (); and with face_id shards corr_tri (N, 3) int64, corr_bary (N, 3),
        corr_xy (N, 2) normalised, corr_w (N,)."""
        return self.to_tensors(self.augmented(int(index)))

    def __getitems__(self, indices: list[int]) -> list[dict[str, Any]]:
        """Items of a batch, the shard fields of all of them read at once (``SplitReader.read_many``: one
        HDF5 read per field and shard). ``torch.utils.data.DataLoader`` calls it with each batch's
        indices; the items equal ``[self[i] for i in indices]``."""
        f = self.split.read_many(indices, self.fields)
        return [self.to_tensors(self.augmented(int(i), frame={k: v[j] for k, v in f.items()}))
                for j, i in enumerate(indices)]  # fmt: skip


def worker_errors(loader: Any) -> Any:
    """Iterate ``loader`` (a ``torch.utils.data.DataLoader``); a mocagen error raised in one of its
    worker processes comes back as the worker's own one-line error (torch re-raises it with the
    worker's traceback folded into the message). Its workers start with SIGINT blocked, so a
    Ctrl-C is the driver's alone (``sigint_held``)."""
    with sigint_held():
        it = iter(loader)  # starts the workers
    while True:
        try:
            batch = next(it)
        except StopIteration:
            return
        except MocagenError as exc:
            raise type(exc)(worker_message(exc)) from None
        yield batch


def worker_message(exc: MocagenError) -> str:
    """The original one-line message of an error torch re-raised from a loader worker."""
    text = str(exc)
    if "\n" not in text:
        return text
    prefix = f"{type(exc).__module__}.{type(exc).__qualname__}: "
    lines = [ln for ln in text.splitlines() if ln.startswith(prefix)]
    return lines[-1][len(prefix):] if lines else first_line(exc)


class ChunkRunSampler:
    """``torch.utils.data.Sampler`` of a :class:`ShardDataset`: every frame once per epoch, as runs of
    ``run`` consecutive frames of one shard (starting at multiples of ``run``, so with ``run``
    dividing the shards' chunk frames, 16 by default, a run never spans two HDF5 chunks), the runs
    in a random order over the whole split, drawn anew each epoch (``dataset.epoch``) from ``seed``.

    A batch of B frames then holds B / run random places of the split, and each chunk it touches
    is decompressed once for ``run`` frames instead of once per frame. ``run`` = 1 is a plain shuffle.
    """

    def __init__(self, dataset: ShardDataset, run: int = 4, seed: int = 0) -> None:
        if run < 1:
            raise ValueError(f"ChunkRunSampler run: expected a positive frame count, found {run}")
        self.dataset, self.run, self.seed = dataset, int(run), seed
        starts, ends, off = [], [], 0
        for shard in dataset.split.shards:
            s = np.arange(off, off + shard.num_frames, self.run)
            starts.append(s)
            ends.append(np.minimum(s + self.run, off + shard.num_frames))
            off += shard.num_frames
        self.starts = np.concatenate(starts) if starts else np.zeros(0, np.int64)
        self.ends = np.concatenate(ends) if ends else np.zeros(0, np.int64)

    def __len__(self) -> int:
        return int((self.ends - self.starts).sum())

    def __iter__(self) -> Any:
        order = np.random.default_rng([self.seed, self.dataset.epoch, 7]).permutation(len(self.starts))
        for k in order:
            yield from range(int(self.starts[k]), int(self.ends[k]))
