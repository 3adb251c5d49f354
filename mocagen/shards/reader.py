"""Read a built dataset: ``open_dataset(DIR) -> Dataset``; numpy + h5py only.

A dataset directory holds ``manifest.json`` and ``shards/{split}-{index:05d}.h5``
(:mod:`mocagen.shards.schema`). The reader lists splits, gives random access to
frames by global index within a split, and iterates clips. Every shard's
``schema_version`` is checked when the dataset is opened. Shards name their joints
and keypoints and the GL renderer that drew them: ``Dataset.joint_names``,
``smpl24_index``, ``lsp14_names``, ``coco17_names``, ``gl_renderers`` (no template needed).

Integrity: every chunk carries HDF5's fletcher32 checksum (schema), verified by HDF5
on every read; a damaged chunk raises ShardError naming the file, the dataset and the
rows, never wrong frames. ``open_dataset(root, verify=True)`` also checks each shard's
sha256 against the manifest before anything is read (it reads every byte once).

Multi-process data loaders: a :class:`Dataset` holds no open HDF5 handle until a
frame is read, and reopens its handles in every new process (it remembers the pid
that opened them; pickling drops them), so it can be handed to forked or spawned
workers as is.
"""

from __future__ import annotations

import bisect
import json
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mocagen.errors import ShardError, first_line
from mocagen.shards.schema import (
    CLIP_FIELDS,
    DATASET_FORMAT,
    FRAME_FIELDS,
    GL_ATTRS,
    INCOMPLETE_SUFFIX,
    MANIFEST_NAME,
    SCHEMA_VERSION,
    SHARD_DIR,
    SHARD_SUFFIX,
)

# Chunk cache per open dataset: one chunk of 16 frames of 512x512 IUV is 12 MiB.
_RDCC_NBYTES = 16 << 20
_MAX_CLIPS = 10_000_000  # refuse clip tables a damaged header could make huge


def _h5py() -> Any:
    import h5py

    try:  # Zstd (and other) filters; plain gzip/lzf shards read without it
        import hdf5plugin  # noqa: F401
    except ImportError:  # pragma: no cover - hdf5plugin is a core dependency
        pass
    return h5py


@dataclass(frozen=True)
class Clip:
    """One (sequence, identity) clip: frames ``start .. start + num_frames - 1`` of its split."""

    split: str
    shard: str
    row: int  # first row in the shard
    start: int  # first global index in the split
    num_frames: int
    sequence_index: int
    identity_index: int
    sequence_id: str
    identity_id: str


@dataclass
class ShardMeta:
    """Header of one shard (read once when the dataset is opened)."""

    path: Path
    split: str
    index: int
    num_frames: int
    height: int
    width: int
    channels: tuple[str, ...]
    fields: tuple[str, ...]
    attrs: dict[str, Any] = field(default_factory=dict)
    clips: list[Clip] = field(default_factory=list)

    def described(self, key: str) -> Any:
        """A self-description attribute (schema SKELETON_ATTRS / GL_ATTRS), or ShardError."""
        if key not in self.attrs:
            raise ShardError(f"{self.path}: attribute {key!r}: expected it (written by builds since issue 12), "
                             "found none; rebuild the dataset with this mocagen to name joints without the template")
        return self.attrs[key]

    @property
    def atlas_version(self) -> int:
        """Chart layout of the shard's U, V (schema ``atlas_version``; 1 where it is absent)."""
        return int(self.attrs.get("atlas_version", 1))

    @property
    def gl(self) -> dict[str, str]:
        """GL vendor / renderer / version of the context that rendered this shard."""
        return {k: str(self.described(k)) for k in GL_ATTRS}


def single_atlas_version(what: str, shards: list[ShardMeta]) -> int:
    """The atlas version all ``shards`` share, or ShardError in one line naming one shard
    of each version found."""
    first: dict[int, Path] = {}
    for s in shards:
        first.setdefault(s.atlas_version, s.path)
    if len(first) > 1:
        found = ", ".join(f"{v} ({p})" for v, p in sorted(first.items()))
        raise ShardError(f"{what}: expected shards of one atlas version (chart layout of U, V), found {found}; "
                         "rebuild the older shards with this mocagen")
    return next(iter(first), 1)


def damaged(path: Path, what: str, exc: BaseException) -> ShardError:
    """The one-line error of a shard whose stored bytes fail to decode."""
    return ShardError(f"{path}: {what}: expected intact data, found a chunk that fails its fletcher32 checksum "
                      f"or does not decode (HDF5: {first_line(exc)}); "
                      f"rebuild it: run 'mocagen build' again with the recipe and output.dir of this dataset "
                      f"(shards that differ from their record are rendered again)")


def _read_rows(fh: Any, path: Path, name: str, rows: Any) -> np.ndarray:
    try:
        return np.asarray(fh[name][rows])
    except OSError as exc:
        where = "" if rows == () else f" rows {rows.start}..{rows.stop - 1}" if isinstance(rows, slice) else f" row {rows}"
        raise damaged(path, f"dataset {name!r}{where}", exc) from exc


def _attr(attrs: Any, key: str, path: Path, default: Any = None) -> Any:
    if key not in attrs:
        if default is not None:
            return default
        raise ShardError(f"{path}: attribute {key!r}: expected it (schema v{SCHEMA_VERSION}), found none")
    val = attrs[key]
    if isinstance(val, np.ndarray) and val.ndim > 0:  # joint_names, smpl24_index, ...
        if val.dtype.kind in "OSU":
            return tuple(v.decode() if isinstance(v, bytes) else str(v) for v in val.tolist())
        return val
    return val.decode() if isinstance(val, bytes) else val.item() if hasattr(val, "item") else val


def read_shard_meta(path: Path, split_hint: str | None = None) -> ShardMeta:
    """Open ``path``, check its schema version and read its header and clip table."""
    h5py = _h5py()
    try:
        fh = h5py.File(path, "r", locking=False)
    except OSError as exc:
        raise ShardError(f"{path}: not a readable HDF5 shard ({exc})") from exc
    with fh:
        try:
            return _shard_meta(fh, path, split_hint)
        except (OSError, KeyError) as exc:  # a damaged header, clip table or link
            raise damaged(path, "header", exc) from exc


def _shard_meta(fh: Any, path: Path, split_hint: str | None) -> ShardMeta:
    version = int(_attr(fh.attrs, "schema_version", path))
    if version != SCHEMA_VERSION:
        raise ShardError(
            f"{path}: schema_version {version}, this mocagen reads schema_version {SCHEMA_VERSION}; "
            "rebuild the dataset with this mocagen or read it with the version that wrote it"
        )
    split = str(_attr(fh.attrs, "split", path, split_hint or ""))
    n = int(fh["iuv"].shape[0]) if "iuv" in fh else 0
    meta = ShardMeta(
        path=path, split=split, index=int(_attr(fh.attrs, "shard_index", path, -1)), num_frames=n,
        height=int(_attr(fh.attrs, "height", path)), width=int(_attr(fh.attrs, "width", path)),
        channels=tuple(json.loads(_attr(fh.attrs, "channels", path, '["iuv"]'))),
        fields=tuple(k for k in FRAME_FIELDS if k in fh),
        attrs={k: _attr(fh.attrs, k, path) for k in fh.attrs},
    )  # fmt: skip
    if "iuv" not in fh:
        raise ShardError(f"{path}: dataset 'iuv': expected (N, H, W, 3) uint8, found none")
    for name in meta.fields:
        if fh[name].shape[0] != n:
            raise ShardError(f"{path}: dataset {name!r}: expected {n} rows like 'iuv', found {fh[name].shape[0]}")
    meta.clips = _read_clips(fh, meta)
    return meta


def _read_clips(fh: Any, meta: ShardMeta) -> list[Clip]:
    if "clips" not in fh:
        raise ShardError(f"{meta.path}: group 'clips': expected it, found none")
    g = fh["clips"]
    missing = [k for k in CLIP_FIELDS if k not in g]
    if missing:
        raise ShardError(f"{meta.path}: clips: expected fields {list(CLIP_FIELDS)}, missing {missing}")
    count = int(g["frame_start"].shape[0])
    if count > _MAX_CLIPS:
        raise ShardError(f"{meta.path}: clips: expected at most {_MAX_CLIPS}, found {count}")
    cols = {k: _read_rows(fh, meta.path, f"clips/{k}", ()) for k in CLIP_FIELDS}
    clips = []
    for i in range(count):
        row, num = int(cols["frame_start"][i]), int(cols["num_frames"][i])
        if row < 0 or num < 0 or row + num > meta.num_frames:
            raise ShardError(f"{meta.path}: clips[{i}]: frames {row}..{row + num} outside 0..{meta.num_frames}")
        sid, iid = cols["sequence_id"][i], cols["identity_id"][i]
        clips.append(Clip(
            split=meta.split, shard=meta.path.name, row=row, start=row, num_frames=num,
            sequence_index=int(cols["sequence_index"][i]), identity_index=int(cols["identity_index"][i]),
            sequence_id=sid.decode() if isinstance(sid, bytes) else str(sid),
            identity_id=iid.decode() if isinstance(iid, bytes) else str(iid),
        ))  # fmt: skip
    return clips


def _manifest_shard_names(manifest: Any, digests: dict[str, str] | None = None) -> list[str]:
    """Every shard file name the manifest lists (any dict with a ``name`` ending .h5);
    fills ``digests`` with name -> sha256 where the manifest gives one."""
    found: list[str] = []

    def walk(node: Any) -> None:
        if isinstance(node, dict):
            name = node.get("name") or node.get("file")
            if isinstance(name, str) and name.endswith(SHARD_SUFFIX):
                found.append(Path(name).name)
                if digests is not None and isinstance(node.get("sha256"), str):
                    digests[Path(name).name] = node["sha256"]
            for v in node.values():
                walk(v)
        elif isinstance(node, list):
            for v in node:
                walk(v)

    walk(manifest.get("shards", manifest) if isinstance(manifest, dict) else manifest)
    return sorted(set(found))


class Split(Sequence[dict[str, np.ndarray]]):
    """The frames of one split, indexed 0 .. len - 1 across its shards (in shard order).

    ``split[i]`` reads one frame as a dict field -> array (per-frame shape of the schema),
    plus ``"index"`` (the global index). ``read(i, fields)`` reads only some fields.
    """

    def __init__(self, name: str, shards: list[ShardMeta]) -> None:
        self.name = name
        self.shards = shards
        self._offsets = [0]
        for s in shards:
            self._offsets.append(self._offsets[-1] + s.num_frames)
        self._clips = [
            Clip(**{**c.__dict__, "start": off + c.row}) for s, off in zip(shards, self._offsets[:-1], strict=True) for c in s.clips
        ]
        self.fields: tuple[str, ...] = tuple(k for k in FRAME_FIELDS if all(k in s.fields for s in shards))
        self._handles: dict[int, Any] = {}
        self._pid = -1

    def __len__(self) -> int:
        return self._offsets[-1]

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_handles"], state["_pid"] = {}, -1
        state.pop("_dsets", None)  # open h5py datasets do not pickle
        return state

    def __repr__(self) -> str:
        return f"Split({self.name!r}, frames={len(self)}, shards={len(self.shards)}, clips={len(self._clips)})"

    def _described(self, key: str) -> Any:
        if not self.shards:
            raise ShardError(f"split {self.name!r}: attribute {key!r}: expected a shard to read it from, found none")
        return self.shards[0].described(key)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The 58 joint names, in the order of ``pose``, ``joints3d_*``, ``joints2d``, ``joints_vis``."""
        return tuple(self._described("joint_names"))

    @property
    def smpl24_index(self) -> np.ndarray:
        """(24,) int64 joint index of each SMPL-24 joint, SMPL order: ``pose[:, smpl24_index]``."""
        return np.asarray(self._described("smpl24_index"), np.int64)

    @property
    def lsp14_names(self) -> tuple[str, ...]:
        """Names of the ``lsp14_2d`` / ``lsp14_3d`` keypoints, in order."""
        return tuple(self._described("lsp14_names"))

    @property
    def coco17_names(self) -> tuple[str, ...]:
        """Names of the ``coco17_2d`` / ``coco17_3d`` keypoints, in order."""
        return tuple(self._described("coco17_names"))

    @property
    def atlas_versions(self) -> list[int]:
        """The distinct atlas versions (chart layouts of U, V) of the split's shards."""
        return sorted({s.atlas_version for s in self.shards})

    @property
    def atlas_version(self) -> int:
        """The one atlas version of the split; ShardError naming a shard of each when they differ."""
        return single_atlas_version(f"split {self.name!r}", self.shards)

    @property
    def gl_renderers(self) -> list[dict[str, str]]:
        """The distinct GL contexts (vendor, renderer, version) that rendered the split's shards."""
        seen = {json.dumps(s.gl, sort_keys=True) for s in self.shards}
        return [json.loads(g) for g in sorted(seen)]

    @property
    def image_size(self) -> tuple[int, int]:
        """(H, W) of the split's images."""
        return (self.shards[0].height, self.shards[0].width) if self.shards else (0, 0)

    def locate(self, index: int) -> tuple[int, int]:
        """Global index -> (shard number, row in the shard)."""
        n = len(self)
        if index < 0:
            index += n
        if not 0 <= index < n:
            raise IndexError(f"split {self.name!r}: index {index} outside 0..{n - 1}")
        k = bisect.bisect_right(self._offsets, index) - 1
        return k, index - self._offsets[k]

    def _file(self, k: int) -> Any:
        if self._pid != os.getpid():  # new process (fork): never reuse the parent's handles
            self._handles, self._pid = {}, os.getpid()
        fh = self._handles.get(k)
        if fh is None:
            fh = _h5py().File(self.shards[k].path, "r", rdcc_nbytes=_RDCC_NBYTES, locking=False)
            self._handles[k] = fh
        return fh

    def read(self, index: int | np.integer, fields: Sequence[str] | None = None) -> dict[str, np.ndarray]:
        """One frame: field -> array. Unknown or absent fields raise ShardError."""
        k, row = self.locate(int(index))
        names = self.fields if fields is None else tuple(fields)
        absent = [f for f in names if f not in self.fields]
        if absent:
            raise ShardError(f"{self.shards[k].path}: fields {absent}: not in this split (has {list(self.fields)})")
        fh = self._file(k)
        out = {name: _read_rows(fh, self.shards[k].path, name, row) for name in names}
        out["index"] = np.asarray(int(index) % max(len(self), 1))
        return out

    def _dataset(self, k: int, name: str) -> Any:
        """The open h5py dataset ``name`` of shard ``k``, looked up once per process."""
        fh = self._file(k)  # resets the handles (and this cache) in a new process
        cache = self.__dict__.setdefault("_dsets", {})
        if cache.get("pid") != self._pid:
            cache.clear()
            cache["pid"] = self._pid
        ds = cache.get((k, name))
        if ds is None:
            ds = cache[(k, name)] = fh[name]
        return ds

    def read_many(self, indices: Sequence[int] | np.ndarray, fields: Sequence[str] | None = None) -> dict[str, np.ndarray]:
        """Several frames in one HDF5 read per field and shard: field -> (N, ...) array in the order of
        ``indices`` (repeats allowed), plus ``"index"`` (N,). Chunk-aligned: per field, the rows that
        fall in one HDF5 chunk are read as one slice (so each chunk is decompressed once per call);
        unchunked fields, per run of consecutive rows. No fancy-index selections (slow in h5py)."""
        names = self.fields if fields is None else tuple(fields)
        absent = [f for f in names if f not in self.fields]
        if absent:
            where = self.shards[0].path if self.shards else self.name
            raise ShardError(f"{where}: fields {absent}: not in this split (has {list(self.fields)})")
        idx = np.asarray(indices, dtype=np.int64).reshape(-1)
        loc = [self.locate(int(i)) for i in idx]
        shard = np.array([k for k, _ in loc], np.int64)
        row = np.array([r for _, r in loc], np.int64)
        out: dict[str, np.ndarray] = {}
        for k in np.unique(shard):
            sel = np.nonzero(shard == k)[0]
            rows, inverse = np.unique(row[sel], return_inverse=True)
            for name in names:
                ds = self._dataset(int(k), name)
                if name not in out:
                    out[name] = np.empty((len(idx), *ds.shape[1:]), ds.dtype)
                group = rows // ds.chunks[0] if ds.chunks else np.cumsum(np.diff(rows, prepend=rows[0] - 1) != 1)
                starts = np.flatnonzero(np.diff(group, prepend=group[0] - 1))
                ends = np.append(starts[1:], len(rows))
                picked = np.empty((len(rows), *ds.shape[1:]), ds.dtype)
                for a, b in zip(starts, ends, strict=True):
                    lo, hi = int(rows[a]), int(rows[b - 1]) + 1
                    if hi - lo == b - a:  # consecutive rows: no intermediate copy
                        ds.read_direct(picked, np.s_[lo:hi], np.s_[a:b])
                    else:
                        picked[a:b] = ds[lo:hi][rows[a:b] - lo]
                out[name][sel] = picked[inverse]
        for name in names:  # an empty request still returns typed, empty arrays
            if name not in out:
                ds = self._dataset(0, name)
                out[name] = np.empty((0, *ds.shape[1:]), ds.dtype)
        out["index"] = idx % max(len(self), 1)
        return out

    def __getitem__(self, index: Any) -> Any:
        if isinstance(index, slice):
            return [self.read(i) for i in range(*index.indices(len(self)))]
        return self.read(index)

    def clips(self) -> list[Clip]:
        """Every clip of the split, in storage order (``Clip.start`` is its global index)."""
        return list(self._clips)

    def read_clip(self, clip: Clip, fields: Sequence[str] | None = None) -> dict[str, np.ndarray]:
        """All frames of one clip in one read per field: field -> (T, ...) array."""
        k, row = self.locate(clip.start)
        names = self.fields if fields is None else tuple(fields)
        fh = self._file(k)
        return {name: _read_rows(fh, self.shards[k].path, name, slice(row, row + clip.num_frames)) for name in names}

    def iter_clips(self, fields: Sequence[str] | None = None) -> Iterator[tuple[Clip, dict[str, np.ndarray]]]:
        for clip in self._clips:
            yield clip, self.read_clip(clip, fields)

    def close(self) -> None:
        for fh in self._handles.values():
            try:
                fh.close()
            except Exception:  # noqa: BLE001 - closing is best effort
                pass
        self._handles = {}
        self.__dict__.pop("_dsets", None)


class Dataset:
    """A dataset directory opened for reading. ``dataset["train"]`` is a :class:`Split`."""

    def __init__(self, root: Path, manifest: dict[str, Any], shards: list[ShardMeta]) -> None:
        self.root = root
        self.manifest = manifest
        by_split: dict[str, list[ShardMeta]] = {}
        for s in sorted(shards, key=lambda s: (s.split, s.index, s.path.name)):
            by_split.setdefault(s.split, []).append(s)
        self._splits = {name: Split(name, metas) for name, metas in by_split.items()}

    @property
    def splits(self) -> list[str]:
        """Names of the splits that have at least one shard."""
        return sorted(self._splits)

    def __getitem__(self, split: str) -> Split:
        if split not in self._splits:
            raise ShardError(f"{self.root}: split {split!r}: expected one of {self.splits}, found none")
        return self._splits[split]

    def __contains__(self, split: object) -> bool:
        return split in self._splits

    def _first(self) -> Split:
        if not self._splits:
            raise ShardError(f"{self.root}: expected at least one shard to read joint names from, found none")
        return self._splits[self.splits[0]]

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The 58 joint names (shard attribute ``joint_names``): ``pose[:, joint_names.index("left_knee")]``."""
        return self._first().joint_names

    @property
    def smpl24_index(self) -> np.ndarray:
        """(24,) joint index of each SMPL-24 joint, SMPL order (shard attribute ``smpl24_index``)."""
        return self._first().smpl24_index

    @property
    def lsp14_names(self) -> tuple[str, ...]:
        return self._first().lsp14_names

    @property
    def coco17_names(self) -> tuple[str, ...]:
        return self._first().coco17_names

    @property
    def atlas_version(self) -> int:
        """The dataset's one atlas version (shard attribute ``atlas_version``, 1 where absent)."""
        return single_atlas_version(str(self.root), [s for sp in self._splits.values() for s in sp.shards])

    @property
    def gl_renderers(self) -> list[dict[str, str]]:
        """The distinct GL contexts (vendor, renderer, version) that rendered the dataset."""
        seen = {json.dumps(g, sort_keys=True) for s in self._splits.values() for g in s.gl_renderers}
        return [json.loads(g) for g in sorted(seen)]

    def __repr__(self) -> str:
        return f"Dataset({str(self.root)!r}, " + ", ".join(f"{k}={len(v)}" for k, v in self._splits.items()) + ")"

    def close(self) -> None:
        for s in self._splits.values():
            s.close()


def read_manifest(out_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """Read ``OUT/manifest.json``; ShardError when absent or not a mocagen dataset."""
    path = Path(out_dir) / MANIFEST_NAME
    if not path.is_file():
        raise ShardError(f"{path}: no manifest; is {out_dir} a finished 'mocagen build' output?")
    try:
        doc = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ShardError(f"{path}: unreadable manifest ({exc})") from exc
    if not isinstance(doc, dict) or doc.get("format") != DATASET_FORMAT:
        raise ShardError(f"{path}: format: expected {DATASET_FORMAT!r}, found {doc.get('format') if isinstance(doc, dict) else doc!r}")
    return doc


def open_dataset(root: str | os.PathLike[str], verify: bool = False) -> Dataset:
    """Open a ``mocagen build`` output directory (``manifest.json`` + ``shards/``).

    Raises ShardError naming the file when the manifest is missing or unreadable, a
    shard it lists is missing or damaged, or a shard is of another schema version.
    Damaged chunks are detected by their fletcher32 checksum when read; ``verify=True``
    also compares every shard's sha256 with the manifest first (reads every byte once).
    """
    root = Path(root)
    mpath = root / MANIFEST_NAME
    if not mpath.is_file():
        raise ShardError(f"{mpath}: expected a dataset manifest, found none; is {root} a 'mocagen build' output?")
    try:
        manifest = json.loads(mpath.read_text())
    except (OSError, ValueError) as exc:
        raise ShardError(f"{mpath}: not readable JSON ({exc})") from exc
    version = manifest.get("schema_version") if isinstance(manifest, dict) else None
    if version is not None and int(version) != SCHEMA_VERSION:
        raise ShardError(
            f"{mpath}: schema_version {version}, this mocagen reads schema_version {SCHEMA_VERSION}; "
            "rebuild the dataset with this mocagen"
        )
    shard_dir = root / SHARD_DIR
    digests: dict[str, str] = {}
    names = _manifest_shard_names(manifest, digests)
    if names:
        missing = [n for n in names if not (shard_dir / n).is_file()]
        if missing:
            raise ShardError(f"{shard_dir}: manifest lists {len(names)} shards, missing {missing[:5]}")
        paths = [shard_dir / n for n in names]
        if verify:
            from mocagen.files import sha256_file

            for p in paths:
                want = digests.get(p.name)
                if want is not None and sha256_file(p) != want:
                    raise ShardError(f"{p}: sha256: expected {want[:16]}... (manifest), found {sha256_file(p)[:16]}...; "
                                     "the shard is damaged: run 'mocagen build' again with the recipe and output.dir "
                                     "of this dataset (it renders such shards again)")
    else:
        paths = sorted(p for p in shard_dir.glob(f"*{SHARD_SUFFIX}") if not p.name.endswith(INCOMPLETE_SUFFIX))
    shards = [read_shard_meta(p, split_hint=p.name.split("-")[0]) for p in paths]
    return Dataset(root, manifest if isinstance(manifest, dict) else {}, shards)
