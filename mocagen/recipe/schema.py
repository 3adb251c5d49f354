"""Recipe dataclasses: the YAML keys of a build recipe, one dataclass per section.

Every field is documented in the README ("Recipe keys"). Types are enforced by
``mocagen.recipe.load``: ``tuple[float, float]`` fields accept ``[lo, hi]`` or a
single number (lo = hi); ``str | None`` fields accept null.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from mocagen.shards.schema import CHANNELS, CODECS


@dataclass(frozen=True)
class IdentitySource:
    """Where body shapes come from: a bank file, or sampled at build time.

    YAML: a path string (``identities: banks/moca.npz``) or a mapping
    ``{sample: N, seed: S}`` (needs anny via ``mocagen.sampling.identities``),
    or ``{random: N, seed: S}``: N(0, 1) betas, no anny (tests, quick looks).
    """

    path: str | None = None
    sample: int | None = None
    random: int | None = None
    seed: int = 0


@dataclass(frozen=True)
class Sources:
    """Inputs.

    motions: glob patterns or files (a string or a list), or ``builtin:synth`` (the
        procedural clips of ``mocagen motions synth``, written into OUT/inputs/motions).
    motion_manifest: a JSON manifest (manifests/*.json) listing motion files with sha256;
        used instead of ``motions`` when set.
    motion_root: directory sequence ids are relative to (default: the common parent).
    identities: see IdentitySource.
    template: body template .npz (default: the cached one, ``mocagen template build``).
    joint_map: retargeting joint map name, or "auto".
    """

    motions: tuple[str, ...] = ()
    motion_manifest: str | None = None
    motion_root: str | None = None
    identities: IdentitySource = field(default_factory=IdentitySource)
    template: str | None = None
    joint_map: str = "auto"


@dataclass(frozen=True)
class CameraSampling:
    """Camera distribution (mocagen.sampling.camera.CameraSpec); ranges are uniform
    [low, high] or one number.

    azimuth_deg: around the body, 0 = in front. elevation_deg: above the horizon.
    distance_m: camera to look-at point. fov_deg: vertical field of view of the full frame.
    roll_deg: around the optical axis. person_px: longer side of the person's box in the
    crop (None: [150, 180] scaled by resolution / 224). image_size: [width, height] of the
    full frame filmed. projection: "perspective" or "orthographic". per: one camera per
    "sequence" (MOCA; shared by its identities) or per "clip" (sequence, identity).
    """

    azimuth_deg: tuple[float, float] = (-180.0, 180.0)
    elevation_deg: tuple[float, float] = (-10.0, 30.0)
    distance_m: tuple[float, float] = (3.0, 8.0)
    fov_deg: tuple[float, float] = (30.0, 60.0)
    roll_deg: tuple[float, float] = (0.0, 0.0)
    person_px: tuple[float, float] | None = None
    image_size: tuple[int, int] = (1920, 1080)
    projection: Literal["perspective", "orthographic"] = "perspective"
    per: Literal["sequence", "clip"] = "sequence"


@dataclass(frozen=True)
class Sampling:
    """shapes_per_sequence: identities rendered per sequence (MOCA: 8).
    frame_stride: keep every n-th frame of the 30 fps clip.
    max_frames: cap per sequence after striding (None: all).
    camera: CameraSampling."""

    shapes_per_sequence: int = 8
    frame_stride: int = 1
    max_frames: int | None = None
    camera: CameraSampling = field(default_factory=CameraSampling)


@dataclass(frozen=True)
class Split:
    """Train/test split, disjoint by sequence AND by identity.

    train_fraction: fraction of sequences and identities in train (floor), e.g. 0.9.
    train_sequences / train_identities: explicit counts overriding the fraction.
    order: "given" (first ones in id order go to train, as MOCA) or "shuffled" (seeded).
    lists: a split-list file (manifests/*_split.json) naming the train and test sequence and
        identity ids explicitly; overrides the fraction and counts.
    """

    train_fraction: float = 0.9
    train_sequences: int | None = None
    train_identities: int | None = None
    order: Literal["given", "shuffled"] = "given"
    lists: str | None = None


@dataclass(frozen=True)
class Render:
    """resolution: [width, height] pixels (square for the "gl" engine: the crop is square).
    channels: image channels
    (iuv always; depth, face_id). platform: GL platform. engine: "gl" (the IUV rasterizer)
    or "stub" (a no-GL stand-in drawing joint discs, for pipeline tests only)."""

    resolution: tuple[int, int] = (224, 224)
    channels: tuple[str, ...] = ("iuv",)
    platform: Literal["auto", "egl", "osmesa"] = "auto"
    engine: Literal["gl", "stub"] = "gl"


@dataclass(frozen=True)
class CompressionSpec:
    """See mocagen.shards.schema.Compression."""

    codec: str = "zstd"
    level: int = 3
    chunk_frames: int = 16
    gt_chunk_frames: int = 256
    gt_shuffle: bool = True


@dataclass(frozen=True)
class Output:
    """dir: dataset directory. shard_size_mb: target shard size (rolled over between
    clips, from the planned frame count). compression: CompressionSpec."""

    dir: str = "out/dataset"
    shard_size_mb: float = 512.0
    compression: CompressionSpec = field(default_factory=CompressionSpec)


@dataclass(frozen=True)
class Parallel:
    """workers: processes (0 = one per CPU). backend: "local" (joblib processes) or
    "dask" (dask.distributed; scheduler address or a LocalCluster). scheduler: tcp://HOST:PORT."""

    workers: int = 2
    backend: Literal["local", "dask", "serial"] = "local"
    scheduler: str | None = None


@dataclass(frozen=True)
class Recipe:
    """A whole recipe. ``seed`` seeds every random choice (with sequence and identity ids);
    ``strict``: a bad input aborts the build instead of being recorded and skipped."""

    name: str = "dataset"
    seed: int = 0
    strict: bool = False
    sources: Sources = field(default_factory=Sources)
    sampling: Sampling = field(default_factory=Sampling)
    split: Split = field(default_factory=Split)
    render: Render = field(default_factory=Render)
    output: Output = field(default_factory=Output)
    parallel: Parallel = field(default_factory=Parallel)
    # The file it was read from (not a YAML key).
    source_path: str = field(default="<recipe>", compare=False)


# Value checks beyond types: dotted key -> (predicate, expected description).
CHOICES: dict[str, tuple[str, ...]] = {
    "output.compression.codec": CODECS,
}
CHANNEL_CHOICES = CHANNELS
# Keys that do not change the dataset's content and are left out of the recipe hash.
NON_CONTENT_KEYS: tuple[str, ...] = ("parallel", "output.dir", "strict", "name", "source_path")
