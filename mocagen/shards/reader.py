"""Read a built dataset: ``open_dataset(DIR) -> Dataset``; numpy + h5py only.

A dataset directory holds ``manifest.json`` and ``shards/{split}-{index:05d}.h5``
(:mod:`mocagen.shards.schema`). The reader lists splits, gives random access to
frames by global index within a split, and iterates clips. Every shard's
``schema_version`` is checked when the dataset is opened. Shards name their joints
and keypoints and the GL renderer that drew them: ``Dataset.joint_names``,
``smpl24_index``, ``lsp14_names``, ``coco17_names``, ``gl_renderers`` (no template needed).

Integrity (:mod:`mocagen.shards.header`, :mod:`mocagen.shards.integrity`): when the dataset
is opened, every shard's metadata digest is compared with the manifest and the attributes
that decide how frames are read (frame and clip counts, split, channels, schema version,
image size) are checked against the manifest; every chunk carries HDF5's fletcher32
checksum, verified by HDF5 on every read. A damaged shard raises one ShardError naming the
file, what could not be read and how to repair it, never wrong frames.
``open_dataset(root, verify=True)`` also checks each shard's sha256 against the manifest
before anything is read (it reads every byte once).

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
from pathlib import Path
from typing import Any

import numpy as np

from mocagen.errors import ShardError
from mocagen.files import json_loads, not_a_file, read_regular
from mocagen.shards.header import Clip, ShardMeta, read_shard_meta, single_atlas_version
from mocagen.shards.integrity import (
    REBUILD,
    chunk_damaged,
    damaged,
    h5py_module,
    read_rows,
    repair_hint,
)
from mocagen.shards.schema import (
    DATASET_FORMAT,
    FRAME_FIELDS,
    MANIFEST_NAME,
    SCHEMA_VERSION,
    SHARD_DIR,
    SHARD_SUFFIX,
)

__all__ = ["Clip", "Dataset", "ShardMeta", "SplitReader", "damaged", "open_dataset", "read_manifest", "read_shard_meta"]

# Chunk cache per open dataset: one chunk of 16 frames of 512x512 IUV is 12 MiB.
_RDCC_NBYTES = 16 << 20


def manifest_records(manifest: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Shard file name -> its entry in a manifest ``read_manifest`` accepted, sorted by name
    (entries whose ``name`` does not end .h5 name no shard)."""
    found = {Path(s["name"]).name: s for s in manifest["shards"] if s["name"].endswith(SHARD_SUFFIX)}
    return dict(sorted(found.items()))


class SkeletonNames:
    """The names a dataset's shards give their joints and keypoints (shard attributes
    ``mocagen.shards.schema.SKELETON_ATTRS``), so no template is needed to read them; a
    subclass says where ``_described(key)`` reads an attribute from."""

    def _described(self, key: str) -> Any:
        raise NotImplementedError

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The 58 joint names, in the order of ``pose``, ``joints3d_*``, ``joints2d``, ``joints_vis``:
        ``pose[:, joint_names.index("left_knee")]``."""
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


class SplitReader(SkeletonNames, Sequence[dict[str, np.ndarray]]):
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
        return f"SplitReader({self.name!r}, frames={len(self)}, shards={len(self.shards)}, clips={len(self._clips)})"

    def _described(self, key: str) -> Any:
        if not self.shards:
            raise ShardError(f"split {self.name!r}: attribute {key!r}: expected a shard to read it from, found none")
        return self.shards[0].described(key)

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
            path = self.shards[k].path
            try:
                fh = h5py_module().File(path, "r", rdcc_nbytes=_RDCC_NBYTES, locking=False)
            except Exception as exc:  # noqa: BLE001 - replaced, truncated or removed since the dataset was opened
                raise damaged(path, "file", exc) from None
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
        out = {name: read_rows(fh, self.shards[k].path, name, row) for name in names}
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
            try:
                ds = cache[(k, name)] = fh[name]
            except Exception as exc:  # noqa: BLE001 - a dataset header that no longer reads
                raise damaged(self.shards[k].path, f"dataset {name!r}", exc) from None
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
                    try:
                        if hi - lo == b - a:  # consecutive rows: no intermediate copy
                            ds.read_direct(picked, np.s_[lo:hi], np.s_[a:b])
                        else:
                            picked[a:b] = ds[lo:hi][rows[a:b] - lo]
                    except Exception as exc:  # noqa: BLE001 - fletcher32 / codec failure of a chunk
                        raise chunk_damaged(self.shards[int(k)].path, f"dataset {name!r} rows {lo}..{hi - 1}", exc) from None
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
        return {name: read_rows(fh, self.shards[k].path, name, slice(row, row + clip.num_frames)) for name in names}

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


class Dataset(SkeletonNames):
    """A dataset directory opened for reading. ``dataset["train"]`` is a :class:`SplitReader`."""

    def __init__(self, root: Path, manifest: dict[str, Any], shards: list[ShardMeta]) -> None:
        self.root = root
        self.manifest = manifest
        by_split: dict[str, list[ShardMeta]] = {}
        for s in sorted(shards, key=lambda s: (s.split, s.index, s.path.name)):
            by_split.setdefault(s.split, []).append(s)
        self._splits = {name: SplitReader(name, metas) for name, metas in by_split.items()}

    @property
    def splits(self) -> list[str]:
        """Names of the splits that have at least one shard."""
        return sorted(self._splits)

    def __getitem__(self, split: str) -> SplitReader:
        if split not in self._splits:
            raise ShardError(f"{self.root}: split {split!r}: expected one of {self.splits}, found none")
        return self._splits[split]

    def __contains__(self, split: object) -> bool:
        return split in self._splits

    def _described(self, key: str) -> Any:
        if not self._splits:
            raise ShardError(f"{self.root}: expected at least one shard to read joint names from, found none")
        return self._splits[self.splits[0]]._described(key)

    @property
    def atlas_version(self) -> int:
        """The dataset's one atlas version (shard attribute ``atlas_version``, 1 where absent)."""
        return single_atlas_version(str(self.root), [s for sp in self._splits.values() for s in sp.shards])

    @property
    def gl_renderers(self) -> list[dict[str, str]]:
        """The distinct GL contexts (vendor, renderer, version) that rendered the dataset."""
        seen = {json.dumps(g, sort_keys=True) for s in self._splits.values() for g in s.gl_renderers}
        return [json.loads(g) for g in sorted(seen)]

    def stored_bytes(self) -> dict[str, int]:
        """Stored (compressed) bytes of each frame field, summed over every shard: field ->
        bytes. A shard whose headers no longer read is one ShardError naming it."""
        per_field: dict[str, int] = {}
        h5py = h5py_module()
        for split in self.splits:
            for meta in self._splits[split].shards:
                try:
                    with h5py.File(meta.path, "r", locking=False) as f:
                        for name, ds in f.items():
                            if isinstance(ds, h5py.Dataset):
                                per_field[name] = per_field.get(name, 0) + int(ds.id.get_storage_size())
                except Exception as exc:  # noqa: BLE001 - changed since the dataset was opened
                    raise damaged(meta.path, "HDF5 header", exc) from None
        return per_field

    def __repr__(self) -> str:
        return f"Dataset({str(self.root)!r}, " + ", ".join(f"{k}={len(v)}" for k, v in self._splits.items()) + ")"

    def close(self) -> None:
        for s in self._splits.values():
            s.close()


def read_manifest(out_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """Read ``OUT/manifest.json``, the one reader of it (open_dataset, inspect, preview,
    validate): one ShardError when it is absent, not a file, not a JSON object, of another
    schema version, not a mocagen dataset's, or without a list of shard entries."""
    root = Path(out_dir)
    path = root / MANIFEST_NAME
    if root.exists() and not root.is_dir():
        raise ShardError(f"{root}: expected a dataset directory (a finished 'mocagen build' output), found a file")
    if not path.is_file():
        found = not_a_file(path) if os.path.lexists(path) else "none"  # a directory, a FIFO, a dangling link
        raise ShardError(f"{path}: expected a dataset manifest, found {found}; is {root} a finished 'mocagen build' "
                         f"output? {repair_hint(root)}")
    try:
        doc = json_loads(read_regular(path).decode("utf-8"))
    except (OSError, ValueError) as exc:  # JSONDecodeError and UnicodeDecodeError are ValueErrors
        raise ShardError(f"{path}: expected the build's JSON manifest, found unreadable bytes ({exc}); "
                         f"{repair_hint(root)}") from None
    if not isinstance(doc, dict):
        raise ShardError(f"{path}: expected a JSON object, found {type(doc).__name__}; {repair_hint(root)}")
    version = doc.get("schema_version")
    if version is not None and version != SCHEMA_VERSION:
        raise ShardError(f"{path}: schema_version {version!r}, this mocagen reads schema_version {SCHEMA_VERSION}; {REBUILD}")
    if doc.get("format") != DATASET_FORMAT:
        raise ShardError(f"{path}: format: expected {DATASET_FORMAT!r}, found {doc.get('format')!r}; {repair_hint(root)}")
    if not isinstance(doc.get("shards"), list) or not all(isinstance(s, dict) and isinstance(s.get("name"), str)
                                                          for s in doc["shards"]):
        raise ShardError(f"{path}: shards: expected a list of shard entries with a 'name', "
                         f"found {str(doc.get('shards'))[:80]!r}; {repair_hint(root)}")
    return doc


def open_dataset(root: str | os.PathLike[str], verify: bool = False) -> Dataset:
    """Open a ``mocagen build`` output directory (``manifest.json`` + ``shards/``).

    Every shard the manifest lists is checked before anything is read from it
    (:mod:`mocagen.shards.header`): its metadata digest against the manifest, its schema
    version, its attributes that decide how frames are read against the manifest. Damaged
    chunks are detected by their fletcher32 checksum when read. ``verify=True`` also
    compares every shard's sha256 with the manifest first (reads every byte once).
    Any failure is one ShardError naming the file and how to repair it.
    """
    root = Path(root)
    manifest = read_manifest(root)
    shard_dir = root / SHARD_DIR
    records = manifest_records(manifest)
    absent = [n for n in records if not (shard_dir / n).is_file()]
    if absent:
        raise ShardError(f"{shard_dir / absent[0]}: expected the shard file manifest.json lists "
                         f"({len(absent)} of {len(records)} absent: {absent[:3]}), found "
                         f"{not_a_file(shard_dir / absent[0]) if os.path.lexists(shard_dir / absent[0]) else 'no file'}; "
                         f"{repair_hint(root)}")  # fmt: skip
    paths = [shard_dir / n for n in records]
    if verify:
        _verify_sha256(paths, records)
    shards = [read_shard_meta(p, p.name.split("-")[0], records.get(p.name), manifest) for p in paths]
    return Dataset(root, manifest, shards)


def _verify_sha256(paths: list[Path], records: dict[str, dict[str, Any]]) -> None:
    from mocagen.files import sha256_file

    for p in paths:
        want = records[p.name].get("sha256")
        if isinstance(want, str):
            got = sha256_file(p)
            if got != want:
                raise damaged(p, "sha256", f"{got[:16]}..., manifest.json records {want[:16]}...")
