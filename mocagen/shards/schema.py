"""The shard schema: what one HDF5 shard file holds, field by field.

A dataset directory (``mocagen build`` output) holds ``manifest.json``, the plan
files under ``plan/`` and shards ``shards/{split}-{index:05d}.h5``. One shard
holds whole (sequence, identity) clips, frames stored contiguously clip by clip.

Layout of a shard (HDF5, every dataset has N = number of frames as first axis):

* ``/<field>`` for every entry of :data:`FRAME_FIELDS` present in the shard
  (image fields only when their channel is enabled in the recipe);
* ``/clips/<name>`` for every entry of :data:`CLIP_FIELDS` (C = number of clips);
* file attributes :data:`SHARD_ATTRS` (joint and keypoint names, the GL renderer).

Image fields come from the channel registry :mod:`mocagen.shards.channels`.

Every dataset is chunked with HDF5's ``fletcher32`` checksum after its codec: a damaged
chunk fails the read (h5py raises OSError; the reader, a ShardError naming the file and
dataset) instead of decoding to wrong values. Variable-length strings (``/clips/*_id``)
are covered only by the shard's sha256 in the manifest.

Conventions (also in docs/shards.md, "Schema"):

* World frame: metres, Y up, body faces +Z, person's left = +X (mocagen.body.skeleton).
* Camera frame: OpenCV, x right, y down, z forward (into the scene), metres.
  ``x_cam = R @ x_world + t``; pixel ``(u, v, 1) ~ K @ x_cam``; pixel (0, 0) is the
  centre of the top-left pixel; u grows to the right, v downwards (image rows).
* ``K`` is the intrinsic matrix of the *stored* (cropped, resized) image of H x W px.
* Weak perspective (HMR / DenseRaC): with ``X = R @ (joints3d_world - joints3d_world[1])``
  (pelvis-relative, joint 1, camera axes) and normalised crop coordinates
  ``x_norm = 2 * joints2d / [W, H] - 1``: ``x_norm ~= s * X[..., :2] + [tx, ty]``.
  ``weak_persp_residual`` is the RMS of that fit in pixels over visible joints.
* ``crop_box`` = (x0, y0, x1, y1): the region of the full virtual sensor image
  (before cropping to the person) that the stored frame covers, in sensor pixels.
* IUV: channel 0 = I (part 0..24, 0 = background), 1 = round(U * 255), 2 = round(V * 255),
  DensePose part numbering (docs/template.md, "IUV atlas").

Names and dtypes here are stable within a SCHEMA_VERSION; readers
(``mocagen.shards.reader``) check ``schema_version`` and refuse other versions.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from mocagen.shards.channels import IMAGE_CHANNELS, RECIPE_CHANNELS, Dim

SCHEMA_VERSION = 1


@dataclass(frozen=True)
class FieldSpec:
    """One per-frame (or per-clip) dataset.

    Attributes:
        name: dataset name in the shard.
        dtype: numpy dtype string.
        shape: per-item shape; "H" / "W" stand for the image height / width.
        channel: recipe channel that enables it (``render.channels``), or None when
            the field is always present.
        units: physical unit or encoding.
        doc: one-line description.
    """

    name: str
    dtype: str
    shape: tuple[Dim, ...]
    channel: str | None
    units: str
    doc: str

    def resolved_shape(self, height: int, width: int) -> tuple[int, ...]:
        """Per-item shape with H, W substituted."""
        dims = {"H": height, "W": width}
        return tuple(dims[d] if isinstance(d, str) else d for d in self.shape)

    @property
    def is_image(self) -> bool:
        return "H" in self.shape


def _f(name: str, dtype: str, shape: tuple[Dim, ...], channel: str | None, units: str, doc: str) -> FieldSpec:
    return FieldSpec(name, dtype, shape, channel, units, doc)


# Per-frame datasets, in the order they are written.
FRAME_FIELDS: dict[str, FieldSpec] = {
    f.name: f
    for f in (
        # -- images (mocagen.shards.channels)
        *(_f(c.name, c.dtype, c.shape, c.enabled_by, c.units, c.doc) for c in IMAGE_CHANNELS.values()),
        # -- body
        _f("pose", "float32", (58, 3), None, "radians, axis-angle", "local joint rotations theta (mocagen.body.skeleton order)"),
        _f("shape", "float32", (50,), None, "unit-variance PCA coefficients", "body shape beta (constant within a clip)"),
        _f("root_translation", "float32", (3,), None, "metres, world", "offset of joint 0 from its rest position"),
        _f("joints3d_world", "float32", (58, 3), None, "metres, world", "posed joint positions"),
        _f("joints3d_cam", "float32", (58, 3), None, "metres, camera", "posed joints in the camera frame"),
        _f("joints2d", "float32", (58, 2), None, "pixels (u, v)", "projection of joints3d_cam through K"),
        _f("joints_vis", "uint8", (58,), None, "1 = visible", "inside the image, on its own parts, not hidden (depth)"),
        _f("lsp14_2d", "float32", (14, 2), None, "pixels (u, v)", "LSP-14 keypoints (template.lsp14_regressor) projected"),
        _f("lsp14_3d", "float32", (14, 3), None, "metres, camera", "LSP-14 keypoints in the camera frame"),
        _f("coco17_2d", "float32", (17, 2), None, "pixels (u, v)", "COCO-17 keypoints (template.coco17_regressor) projected"),
        _f("coco17_3d", "float32", (17, 3), None, "metres, camera", "COCO-17 keypoints in the camera frame"),
        # -- camera
        _f("K", "float32", (3, 3), None, "pixels", "intrinsics of the stored image"),
        _f("R", "float32", (3, 3), None, "rotation world -> camera", "x_cam = R @ x_world + t"),
        _f("t", "float32", (3,), None, "metres", "translation world -> camera"),
        _f("weak_persp", "float32", (3,), None, "(s, tx, ty), normalised crop coords", "weak-perspective camera fit"),
        _f("weak_persp_residual", "float32", (), None, "pixels RMS", "residual of the weak-perspective fit"),
        _f("crop_box", "float32", (4,), None, "sensor pixels (x0, y0, x1, y1)", "region of the sensor image stored"),
        # -- ids
        _f("sequence_index", "int32", (), None, "index into plan/sequences.csv", "which motion sequence"),
        _f("identity_index", "int32", (), None, "index into plan/identities.csv", "which body identity"),
        _f("frame_index", "int32", (), None, "frame of the 30 fps retargeted clip", "frame within the sequence"),
        _f("source_fps", "float32", (), None, "frames per second", "frame rate of the source motion file"),
    )
}

# Per-clip datasets under /clips (one row per (sequence, identity) clip in the shard).
CLIP_FIELDS: dict[str, FieldSpec] = {
    f.name: f
    for f in (
        _f("sequence_index", "int32", (), None, "index into plan/sequences.csv", "sequence of the clip"),
        _f("identity_index", "int32", (), None, "index into plan/identities.csv", "identity of the clip"),
        _f("frame_start", "int64", (), None, "row in this shard", "first frame of the clip"),
        _f("num_frames", "int32", (), None, "frames", "frames of the clip in this shard"),
        _f("sequence_id", "str", (), None, "utf-8", "sequence id (path relative to the motion root)"),
        _f("identity_id", "str", (), None, "utf-8", "identity id from the identity bank"),
    )
}

# Image channels a recipe may enable (render.channels); "iuv" is mandatory.
CHANNELS: tuple[str, ...] = RECIPE_CHANNELS

# File attributes of every shard: name -> (type, meaning).
SHARD_ATTRS: dict[str, tuple[str, str]] = {
    "schema_version": ("int", "SCHEMA_VERSION of this file"),
    "template_hash": ("str", "Template.content_hash of the body template used"),
    "atlas_version": ("int", "chart layout of the iuv U, V (Template.atlas_version): 2 DensePose's; "
                      "absent in datasets of atlas version 1 (V along every part)"),
    "recipe_hash": ("str", "sha256 of the content keys of the resolved recipe (plan/recipe.json)"),
    "mocagen_version": ("str", "mocagen.__version__ that wrote it"),
    "split": ("str", "'train' or 'test'"),
    "shard_index": ("int", "index within the split"),
    "num_frames": ("int", "N"),
    "num_clips": ("int", "C"),
    "height": ("int", "image height H, pixels"),
    "width": ("int", "image width W, pixels"),
    "channels": ("str", "JSON list of the image channels present"),
    "compression": ("str", "JSON of the compression settings used"),
    "codec_library": ("str", "library and version that encoded the chunks (same data + same library = same bytes)"),
    "skipped": ("str", "JSON list of the clips planned here but skipped, with reasons"),
    # Self-description: joint order and the renderer really used (no template needed).
    "joint_names": ("str[58]", "names of the 58 joints, in the order of pose / joints3d_* / joints2d / joints_vis"),
    "smpl24_index": ("int64[24]", "joint index of each SMPL-24 joint, SMPL order (pose[:, smpl24_index])"),
    "lsp14_names": ("str[14]", "names of the lsp14_2d / lsp14_3d keypoints, in order"),
    "coco17_names": ("str[17]", "names of the coco17_2d / coco17_3d keypoints, in order"),
    "gl_vendor": ("str", "GL_VENDOR of the GL context that rendered the images ('none' for the stub engine)"),
    "gl_renderer": ("str", "GL_RENDERER of that context, e.g. 'llvmpipe (LLVM 15.0.6, 256 bits)'"),
    "gl_version": ("str", "GL_VERSION of that context"),
}

# The attributes above written by a build (mocagen.pipeline), not by ShardWriter itself.
SKELETON_ATTRS: tuple[str, ...] = ("joint_names", "smpl24_index", "lsp14_names", "coco17_names")
GL_ATTRS: tuple[str, ...] = ("gl_vendor", "gl_renderer", "gl_version")

SPLITS: tuple[str, ...] = ("train", "test")
SHARD_DIR = "shards"
SHARD_SUFFIX = ".h5"
INCOMPLETE_SUFFIX = ".incomplete"
MANIFEST_NAME = "manifest.json"
DATASET_FORMAT = "mocagen-dataset"  # manifest.json "format"
# manifest.json keys every reader of it needs, and their JSON types (inspect refuses, validate fails others)
MANIFEST_KEYS: dict[str, type] = {
    "schema_version": int, "mocagen_version": str, "recipe_hash": str, "template_hash": str, "resolution": list,
    "channels": list, "compression": dict, "frames": int, "bytes": int, "splits": dict, "skipped": list}  # fmt: skip
SPLIT_COUNTS = ("frames", "clips", "shards", "bytes")  # manifest.json splits.NAME.KEY, ints
PLAN_DIR = "plan"


def shard_name(split: str, index: int) -> str:
    """File name of shard ``index`` of ``split``: ``train-00003.h5``."""
    return f"{split}-{index:05d}{SHARD_SUFFIX}"


def fields_for_channels(channels: tuple[str, ...] | list[str]) -> list[FieldSpec]:
    """Per-frame fields present in a shard with image ``channels`` enabled."""
    return [f for f in FRAME_FIELDS.values() if f.channel is None or f.channel in channels]


def numpy_dtype(spec: FieldSpec) -> Any:
    """numpy / h5py dtype of a field (variable-length UTF-8 for "str")."""
    if spec.dtype == "str":
        import h5py

        return h5py.string_dtype("utf-8")
    return np.dtype(spec.dtype)


def frame_nbytes(channels: tuple[str, ...] | list[str], height: int, width: int) -> dict[str, int]:
    """Uncompressed bytes a frame of each field occupies."""
    out: dict[str, int] = {}
    for f in fields_for_channels(channels):
        out[f.name] = int(np.prod(f.resolved_shape(height, width), dtype=np.int64)) * np.dtype(f.dtype).itemsize
    return out


@dataclass(frozen=True)
class Compression:
    """How shard datasets are compressed (recipe ``output.compression``).

    Attributes:
        codec: "zstd" (hdf5plugin Zstd, default), "gzip", "lzf" or "none". Readable with
            plain h5py (gzip, lzf, none) or h5py + ``import hdf5plugin`` (zstd).
        level: codec level (zstd 1..22, gzip 1..9; ignored by lzf / none).
        chunk_frames: frames per chunk of the image datasets; ground-truth datasets use
            ``gt_chunk_frames``. Bigger chunks compress better and read randomly slower.
        gt_shuffle: HDF5 byte-shuffle before compressing float ground truth (helps float32).
    """

    codec: str = "zstd"
    level: int = 3
    chunk_frames: int = 16
    gt_chunk_frames: int = 256
    gt_shuffle: bool = True


CODECS: tuple[str, ...] = ("zstd", "gzip", "lzf", "none")
DEFAULT_COMPRESSION = Compression()
