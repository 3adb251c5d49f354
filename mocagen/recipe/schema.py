"""Recipe dataclasses: the YAML keys of a build recipe, one dataclass per section.

Every field is documented in docs/recipes.md ("Keys"). Types are enforced by
``mocagen.recipe.load``: ``tuple[float, float]`` fields accept ``[lo, hi]`` or a
single number (lo = hi); ``str | None`` fields accept null.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from mocagen.geometry.projection import MIN_DEPTH_M
from mocagen.motion.clip import MAX_CLIP_FRAMES
from mocagen.sampling.camera import CameraSpec
from mocagen.sampling.identities import MAX_RECIPE_IDENTITIES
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
    optional_motions: globs like ``motions`` that may match nothing (a corpus that is only
        on some machines, e.g. ``../shared/data/motion/**/*.bvh``): logged, not an error.
    motion_manifest: a JSON manifest (manifests/*.json) listing motion files with sha256;
        used instead of ``motions`` when set.
    motion_root: directory sequence ids are relative to (default: the common parent).
    identities: see IdentitySource.
    template: body template .npz (default: the cached one, ``mocagen template build``).
    joint_map: retargeting joint map name, or "auto".
    corpus_root: folder of the motion corpora; ``{corpus_root}`` in a glob of ``motions``,
        ``optional_motions`` or ``fallback_motions`` is replaced by it (one key moves them all).
    fallback_motions: globs or ``builtin:synth:N:SEED`` used instead when ``optional_motions``
        match nothing (no corpus on this machine); ``motions`` may then be empty.
    """

    motions: tuple[str, ...] = ()
    optional_motions: tuple[str, ...] = ()
    motion_manifest: str | None = None
    motion_root: str | None = None
    identities: IdentitySource = field(default_factory=IdentitySource)
    template: str | None = None
    joint_map: str = "auto"
    corpus_root: str | None = None
    fallback_motions: tuple[str, ...] = ()


@dataclass(frozen=True)
class Sampling:
    """shapes_per_sequence: identities rendered per sequence (MOCA: 8).
    frame_stride: keep every n-th frame of the 30 fps clip.
    max_frames: cap per sequence after striding (None: all).
    min_clip_s / min_motion_deg: clips shorter (at 30 fps) or whose joints turn less than this
        (a T-pose-only file) are skipped, one line each.
    pose_offsets: scale of the constant joint offsets added to each train-split body at the
        joints rigs disagree on (neck, head, collars, shoulder twist, wrists, hands;
        mocagen.sampling.offsets); 0: none.
    camera: mocagen.sampling.camera.CameraSpec."""

    shapes_per_sequence: int = 8
    frame_stride: int = 1
    max_frames: int | None = None
    min_clip_s: float = 0.0
    min_motion_deg: float = 0.0
    pose_offsets: float = 0.0
    camera: CameraSpec = field(default_factory=CameraSpec)


@dataclass(frozen=True)
class SplitSpec:
    """Train/test split, disjoint by sequence AND by identity.

    train_fraction: fraction of sequences and identities in train (floor), e.g. 0.9.
    train_sequences / train_identities: explicit counts overriding the fraction.
    order: "given" (first ones in id order go to train, as MOCA) or "shuffled" (seeded).
    lists: a split-list file (manifests/*_split.json) naming the train and test sequence and
        identity ids explicitly; overrides the fraction and counts.
    group_by: split whole groups of sequences (mocagen.motion.corpus): "source" (corpus),
        "subject" (CMU subject, Bandai dataset + content), "content" (CMU subject, Bandai
        action whatever the style) or "none" (every sequence its own group).
    test_groups: fnmatch patterns of group names (as in plan/sequences.csv) that form the
        test split, the rest train; overrides the fraction and train_sequences. Matching
        every group (``["*"]``) makes an evaluation set: no train split.
    """

    train_fraction: float = 0.9
    train_sequences: int | None = None
    train_identities: int | None = None
    order: Literal["given", "shuffled"] = "given"
    lists: str | None = None
    group_by: Literal["none", "source", "subject", "content"] = "none"
    test_groups: tuple[str, ...] = ()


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
    split: SplitSpec = field(default_factory=SplitSpec)
    render: Render = field(default_factory=Render)
    output: Output = field(default_factory=Output)
    parallel: Parallel = field(default_factory=Parallel)
    # The file it was read from (not a YAML key).
    source_path: str = field(default="<recipe>", compare=False)


@dataclass(frozen=True)
class Bound:
    """Allowed numbers of a key: lo..hi, inclusive unless ``open_lo`` / ``open_hi``; None is
    unbounded. Every number must also be finite. For a ``[lo, hi]`` range both ends obey the
    bound and lo <= hi."""

    lo: float | None = None
    hi: float | None = None
    open_lo: bool = False
    open_hi: bool = False

    def holds(self, x: float) -> bool:
        if x != x or x in (float("inf"), float("-inf")):
            return False
        if self.lo is not None and (x <= self.lo if self.open_lo else x < self.lo):
            return False
        return not (self.hi is not None and (x >= self.hi if self.open_hi else x > self.hi))

    def describe(self, integer: bool) -> str:
        """``in 1..4096`` for ints, ``in (0, 180)`` / ``in [0, 1e+06]`` / ``> 0`` for numbers."""
        lo, hi = (None if v is None else (int(v) if integer else v) for v in (self.lo, self.hi))
        if integer and lo is not None and hi is not None:
            return f"in {lo}..{hi}"
        if lo is not None and hi is not None:
            return f"in {'(' if self.open_lo else '['}{lo:g}, {hi:g}{')' if self.open_hi else ']'}"
        if lo is not None:
            return f"{'>' if self.open_lo else '>='} {lo:g}"
        return f"{'<' if self.open_hi else '<='} {hi:g}" if hi is not None else "(finite)"


SEED_MAX = 2**63 - 1
MAX_SHAPES_PER_SEQUENCE = 1000
MAX_IMAGE_SIDE = 16384
MAX_CHUNK_FRAMES = 1024
MAX_GT_CHUNK_FRAMES = 65536
MAX_CHUNK_BYTES = 2**32 - 1  # HDF5's limit on one chunk
MAX_SHARD_MB = 1_000_000.0
MAX_WORKERS = 4096
# Codec levels (output.compression.level) a codec accepts; lzf and none ignore it.
CODEC_LEVELS: dict[str, tuple[int, int]] = {"zstd": (1, 22), "gzip": (0, 9)}

# Every numeric key and its bound (ints: lo..hi; numbers and [lo, hi] ranges: finite and
# within). tests/recipe/test_limits.py checks that every int / number key of Recipe is here;
# docs/recipes.md's key table lists them. Cross-key rules (person_px <= the crop side, square
# resolution, codec levels, chunk bytes, output.dir) are in mocagen.recipe.load._check_values.
LIMITS: dict[str, Bound] = {
    "seed": Bound(0, SEED_MAX),
    "sources.identities.sample": Bound(1, MAX_RECIPE_IDENTITIES),
    "sources.identities.random": Bound(1, MAX_RECIPE_IDENTITIES),
    "sources.identities.seed": Bound(0, SEED_MAX),
    "sampling.shapes_per_sequence": Bound(1, MAX_SHAPES_PER_SEQUENCE),
    "sampling.frame_stride": Bound(1, MAX_CLIP_FRAMES),
    "sampling.max_frames": Bound(1, MAX_CLIP_FRAMES),
    "sampling.min_clip_s": Bound(0.0, 600.0),
    "sampling.min_motion_deg": Bound(0.0, 180.0),
    "sampling.pose_offsets": Bound(0.0, 2.0),
    "sampling.camera.azimuth_deg": Bound(-360.0, 360.0),
    "sampling.camera.elevation_deg": Bound(-90.0, 90.0),
    "sampling.camera.distance_m": Bound(MIN_DEPTH_M, 1000.0, open_lo=True),
    "sampling.camera.fov_deg": Bound(0.0, 180.0, open_lo=True, open_hi=True),
    "sampling.camera.roll_deg": Bound(-360.0, 360.0),
    "sampling.camera.person_px": Bound(0.0, float(MAX_IMAGE_SIDE), open_lo=True),
    "sampling.camera.image_size": Bound(1, MAX_IMAGE_SIDE),
    "split.train_fraction": Bound(0.0, 1.0, open_lo=True, open_hi=True),
    "split.train_sequences": Bound(1, None),
    "split.train_identities": Bound(1, None),
    "render.resolution": Bound(16, 4096),
    "output.shard_size_mb": Bound(0.0, MAX_SHARD_MB, open_lo=True),
    "output.compression.level": Bound(0, 22),
    "output.compression.chunk_frames": Bound(1, MAX_CHUNK_FRAMES),
    "output.compression.gt_chunk_frames": Bound(1, MAX_GT_CHUNK_FRAMES),
    "parallel.workers": Bound(0, MAX_WORKERS),
}

# Value checks beyond types: dotted key -> allowed values.
CHOICES: dict[str, tuple[str, ...]] = {
    "output.compression.codec": CODECS,
}
CHANNEL_CHOICES = CHANNELS
# Keys that do not change the dataset's content and are left out of the recipe hash. Where
# inputs live is one of them: what they hold enters the plan hash through the inputs
# (sequence ids, sha256s, split, betas) and the template's content hash.
NON_CONTENT_KEYS: tuple[str, ...] = (
    "parallel", "output.dir", "strict", "name", "source_path",
    "sources.motions", "sources.optional_motions", "sources.motion_root", "sources.motion_manifest",
    "sources.corpus_root", "sources.fallback_motions", "sources.template", "sources.identities.path", "split.lists",
)
# Keys left out of the recipe hash while at these values: the split they give is the
# split without them, so recipes that do not use them keep their hash.
NEUTRAL_DEFAULTS: dict[str, object] = {"split.group_by": "none", "split.test_groups": [],
                                       "sampling.min_clip_s": 0.0, "sampling.min_motion_deg": 0.0,
                                       "sampling.pose_offsets": 0.0}
