"""Write one shard: whole clips appended frame-contiguously, atomically published.

``ShardWriter(path, height=, width=, channels=, compression=, attrs=)`` writes
``NAME.h5.PID-RANDOM.incomplete`` beside ``path`` (:func:`mocagen.files.temp_path`, a name
no other writer uses); ``close()`` flushes, fsyncs, hashes and renames it to ``path``, so a
file under its final name is always complete. ``abort()`` removes
the partial file. As a context manager: a clean ``with`` block publishes the shard
(``close()``, its ShardInfo then in ``writer.info``), an exception aborts it.

Byte-identical output. The same frames give the same file bytes, whatever the batching
of the calls that delivered them and whatever else the writing process loaded:

* Chunks are encoded here, not by HDF5's filter pipeline (see :class:`ChunkEncoder`),
  and stored with ``write_direct_chunk``; the bytes depend on one codec library.
* Frames are buffered and every chunk is written whole, once, one chunk per resize, in
  one canonical order (by the row its chunk ends at, then field order), so the file
  layout does not depend on how many frames each ``add_frames`` call carried.
* No timestamps (``track_times=False``), attributes in a fixed order, the format
  bounded by ``libver``.

Integrity: every dataset carries HDF5's ``fletcher32`` checksum, one per chunk; HDF5
verifies it on every read, so a flipped byte fails the read instead of decoding to
wrong frames (the reader names file, dataset and rows). The rest of the file, the HDF5
metadata, is covered by ``ShardInfo.meta_sha256`` (:mod:`mocagen.shards.integrity`).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mocagen.errors import ShardError
from mocagen.files import publish, sha256_file, temp_path
from mocagen.shards.channels import RECIPE_CHANNELS
from mocagen.shards.integrity import fletcher32, metadata_digest
from mocagen.shards.schema import (
    CLIP_FIELDS,
    DEFAULT_COMPRESSION,
    SCHEMA_VERSION,
    Compression,
    FieldSpec,
    fields_for_channels,
    numpy_dtype,
)

# Chunk cache per dataset while writing; whole-chunk writes need little, reads of a
# full chunk of 512x512 IUV need 12 MiB.
_RDCC_NBYTES = 64 << 20
# Oldest file-format objects (readable by HDF5 >= 1.8), newest allowed v1.10: the format
# of a shard does not follow the HDF5 version that writes it.
_LIBVER = ("earliest", "v110")


@dataclass(frozen=True)
class ShardInfo:
    """What a finished shard holds (goes into manifest.json)."""

    name: str
    sha256: str
    bytes: int
    num_frames: int
    num_clips: int
    sequences: list[int]
    identities: list[int]
    meta_sha256: str = ""  # mocagen.shards.integrity.metadata_digest


class ChunkEncoder:
    """Encodes whole chunks as HDF5's filter pipeline (shuffle, codec, fletcher32) would.

    Why not let HDF5 compress: hdf5plugin's Zstd filter (libh5zstd.so) bundles zstd but
    exports its ZSTD_* symbols and calls them through the PLT, so when a process has a
    libzstd.so in its global symbol scope before the filter is loaded (Mesa pulls the
    system libzstd in with the GL context), the filter binds part of its zstd to that
    library: a render worker that created its GL context before ``import hdf5plugin``
    wrote other bytes than one that imported hdf5plugin first (a resumed build reads a
    shard first), for the same data. Here zstd is python-zstandard, whose zstd is linked
    in with hidden symbols (nothing can interpose it), gzip is the interpreter's zlib;
    the filter is used only to decode. The bytes then depend on the codec library alone
    (its version is recorded in the shard attribute ``codec_library``), never on import
    order or worker history. lzf and none go through HDF5 (its own code, no interposed
    library); the fletcher32 of every codec is HDF5's checksum, computed by
    :func:`fletcher32` for the chunks encoded here.
    """

    def __init__(self, compression: Compression) -> None:
        self.codec = compression.codec
        self.level = compression.level
        self.library = ""
        self._compress: Any = None
        if self.codec == "zstd":
            try:
                import zstandard
            except ImportError as exc:  # pragma: no cover - a core dependency
                raise ShardError(f"output.compression.codec: zstd needs python-zstandard ({exc}); pip install zstandard") from exc
            cctx = zstandard.ZstdCompressor(level=self.level, write_content_size=True, write_checksum=False, threads=0)
            self._compress = cctx.compress
            self.library = f"python-zstandard {zstandard.__version__} (zstd {zstandard.ZSTD_VERSION[0]}.{zstandard.ZSTD_VERSION[1]}.{zstandard.ZSTD_VERSION[2]})"
        elif self.codec == "gzip":
            import zlib

            self._compress = lambda raw: zlib.compress(raw, self.level)
            self.library = f"zlib {zlib.ZLIB_RUNTIME_VERSION}"

    @property
    def direct(self) -> bool:
        """True when chunks are encoded here (zstd, gzip)."""
        return self._compress is not None

    def encode(self, chunk: np.ndarray, shuffle: bool) -> bytes:
        """The stored bytes of one whole chunk (C-contiguous array of the chunk's shape)."""
        raw = np.ascontiguousarray(chunk)
        size = raw.dtype.itemsize
        buf = raw.view(np.uint8).reshape(-1, size).T.tobytes() if shuffle and size > 1 else raw.tobytes()
        body = self._compress(buf)
        return body + fletcher32(body).to_bytes(4, "little")


def filter_kwargs(compression: Compression, image: bool) -> dict[str, Any]:
    """h5py ``create_dataset`` keyword arguments of a codec (with fletcher32 always)."""
    if compression.codec == "zstd":
        import hdf5plugin

        kw: dict[str, Any] = dict(hdf5plugin.Zstd(clevel=compression.level))
    elif compression.codec == "gzip":
        kw = {"compression": "gzip", "compression_opts": compression.level}
    elif compression.codec == "lzf":
        kw = {"compression": "lzf"}
    elif compression.codec == "none":
        kw = {}
    else:
        raise ShardError(f"output.compression.codec: expected zstd, gzip, lzf or none, found {compression.codec!r}")
    if not image and compression.gt_shuffle and compression.codec != "none":
        kw["shuffle"] = True
    kw["fletcher32"] = True
    return kw


def _attr_value(val: Any) -> Any:
    """An attribute value h5py stores as is (str sequences as variable-length UTF-8)."""
    if isinstance(val, (list, tuple)) and val and all(isinstance(v, str) for v in val):
        import h5py

        return np.array(val, dtype=h5py.string_dtype("utf-8"))
    return val


class ShardWriter:
    """Append clips to a new shard file.

    Args:
        path: final path (``.../train-00000.h5``); writing goes to ``tmp_path``, ``NAME.h5.PID-RANDOM.incomplete``.
        height, width: image size H, W.
        channels: enabled image channels (``iuv`` plus optional ``depth``, ``face_id``).
        compression: codec settings.
        attrs: file attributes (schema_version and mocagen_version are filled in).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        height: int,
        width: int,
        channels: tuple[str, ...] | list[str] = ("iuv",),
        compression: Compression = DEFAULT_COMPRESSION,
        attrs: dict[str, Any] | None = None,
    ) -> None:
        import h5py

        from mocagen import __version__

        self.path = Path(path)
        self.tmp_path = temp_path(self.path)
        self.height, self.width = int(height), int(width)
        self.channels = tuple(channels)
        unknown = [c for c in self.channels if c not in RECIPE_CHANNELS]
        if unknown or "iuv" not in self.channels:
            raise ShardError(f"{self.path}: channels: expected 'iuv' and others among {list(RECIPE_CHANNELS)}, "
                             f"found {list(self.channels)}")
        self.compression = compression
        self.fields: list[FieldSpec] = fields_for_channels(self.channels)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._encoder = ChunkEncoder(compression)
        self._h5 = h5py.File(self.tmp_path, "w", rdcc_nbytes=_RDCC_NBYTES, locking=False, libver=_LIBVER)
        base = {
            "schema_version": SCHEMA_VERSION,
            "mocagen_version": __version__,
            "height": self.height,
            "width": self.width,
            "channels": json.dumps(list(self.channels)),
            "compression": json.dumps(asdict(compression), sort_keys=True),
            "codec_library": self._encoder.library or f"hdf5 {h5py.version.hdf5_version}",
        }
        self.set_attrs(**{**base, **(attrs or {})})
        self._datasets = {f.name: self._create(f) for f in self.fields}
        self._pending: dict[str, list[np.ndarray]] = {f.name: [] for f in self.fields}
        self._pending_frames = 0
        self._written = 0
        self._clips: dict[str, list[Any]] = {name: [] for name in CLIP_FIELDS}
        self._closed = False
        self._open_clip: dict[str, Any] | None = None
        self.info: ShardInfo | None = None  # set by close()

    def set_attrs(self, **attrs: Any) -> None:
        """Set file attributes (before close). A list or tuple of str is stored as a 1-D
        array of UTF-8 strings (``joint_names``: ``f.attrs["joint_names"][3]`` is a str)."""
        for key, val in attrs.items():
            self._h5.attrs[key] = _attr_value(val)

    def _create(self, spec: FieldSpec) -> Any:
        shape = spec.resolved_shape(self.height, self.width)
        chunk = self.compression.chunk_frames if spec.is_image else self.compression.gt_chunk_frames
        return self._h5.create_dataset(
            spec.name,
            shape=(0, *shape),
            maxshape=(None, *shape),
            dtype=numpy_dtype(spec),
            chunks=(chunk, *shape),
            track_times=False,
            **filter_kwargs(self.compression, spec.is_image),
        )

    @property
    def num_frames(self) -> int:
        """Frames added so far (written or buffered)."""
        return self._written + self._pending_frames

    def add_clip(self, frames: dict[str, np.ndarray], sequence_index: int, identity_index: int,
                 sequence_id: str, identity_id: str) -> None:
        """Append one clip: ``frames[name]`` has shape (T, *field shape) for every field."""
        self.begin_clip(sequence_index, identity_index, sequence_id, identity_id)
        self.add_frames(frames)
        self.end_clip()

    def begin_clip(self, sequence_index: int, identity_index: int, sequence_id: str, identity_id: str) -> None:
        """Start a clip whose frames follow through ``add_frames`` (streaming, bounded memory)."""
        if self._closed or self._open_clip is not None:
            raise ShardError(f"{self.path}: begin_clip while a clip is open or after close")
        self._open_clip = {"sequence_index": sequence_index, "identity_index": identity_index,
                           "frame_start": self.num_frames, "sequence_id": sequence_id, "identity_id": identity_id}

    def add_frames(self, frames: dict[str, np.ndarray]) -> None:
        """Append frames of the open clip: ``frames[name]`` (n, *field shape)."""
        if self._open_clip is None:
            raise ShardError(f"{self.path}: add_frames outside begin_clip/end_clip")
        n = self._check_clip(frames)
        for spec in self.fields:
            self._pending[spec.name].append(np.ascontiguousarray(frames[spec.name], dtype=spec.dtype))
        self._pending_frames += n
        self._flush(final=False)

    def end_clip(self) -> None:
        """Close the open clip and record it in the clip table."""
        clip = self._open_clip
        if clip is None:
            raise ShardError(f"{self.path}: end_clip without begin_clip")
        clip["num_frames"] = self.num_frames - clip["frame_start"]
        for key in CLIP_FIELDS:
            self._clips[key].append(clip[key])
        self._open_clip = None

    def _check_clip(self, frames: dict[str, np.ndarray]) -> int:
        missing = [f.name for f in self.fields if f.name not in frames]
        if missing:
            raise ShardError(f"{self.path}: clip lacks fields {missing}")
        n = int(np.shape(frames["iuv"])[0])
        for spec in self.fields:
            want = (n, *spec.resolved_shape(self.height, self.width))
            got = np.shape(frames[spec.name])
            if tuple(got) != want:
                raise ShardError(f"{self.path}: field {spec.name}: expected shape {want}, found {tuple(got)}")
        return n

    def _step(self, spec: FieldSpec) -> int:
        return self.compression.chunk_frames if spec.is_image else self.compression.gt_chunk_frames

    def _flush(self, final: bool) -> None:
        """Write the buffered frames in whole chunks (a last partial chunk when ``final``).

        Chunks go one by one, ordered by the row they end at, then by field order: the
        same frames give the same sequence of HDF5 calls however they were delivered.
        """
        jobs = []  # (end row, field number, spec, rows)
        for k, spec in enumerate(self.fields):
            have = sum(len(p) for p in self._pending[spec.name])
            step = self._step(spec)
            count = have if final else (have // step) * step
            if count == 0:
                continue
            pending = self._pending[spec.name]
            data = np.concatenate(pending) if len(pending) > 1 else pending[0]
            self._pending[spec.name] = [data[count:]] if count < len(data) else []
            lo = self._datasets[spec.name].shape[0]
            for a in range(0, count, step):
                rows = data[a : min(a + step, count)]
                jobs.append((lo + a + len(rows), k, spec, rows))
        for _end, _k, spec, rows in sorted(jobs, key=lambda j: (j[0], j[1])):
            self._write_chunk(spec, rows)
        self._written = self._datasets["iuv"].shape[0]
        self._pending_frames = sum(len(p) for p in self._pending["iuv"])

    def _write_chunk(self, spec: FieldSpec, rows: np.ndarray) -> None:
        """Append ``rows`` (at most one chunk) at the end of dataset ``spec.name``."""
        ds = self._datasets[spec.name]
        lo, n, step = ds.shape[0], len(rows), self._step(spec)
        ds.resize(lo + n, axis=0)
        if not self._encoder.direct:
            ds[lo : lo + n] = rows
            return
        if n < step:  # an edge chunk is stored whole, padded with the fill value (0)
            full = np.zeros((step, *rows.shape[1:]), rows.dtype)
            full[:n] = rows
            rows = full
        shuffle = bool(ds.shuffle)
        ds.id.write_direct_chunk((lo,) + (0,) * (ds.ndim - 1), self._encoder.encode(rows, shuffle), 0)

    def close(self, before_publish: Callable[[], None] | None = None) -> ShardInfo:
        """Finish the file, fsync, hash and rename to the final name. ``before_publish`` is
        called just before the rename (a build checks its driver is alive); when it raises,
        the file is removed and nothing is published."""
        if self._open_clip is not None:
            raise ShardError(f"{self.path}: close with a clip still open")
        self._flush(final=True)
        grp = self._h5.create_group("clips", track_order=False)
        for name, spec in CLIP_FIELDS.items():
            values = self._clips[name]
            data = np.array(values, dtype=object) if spec.dtype == "str" else np.asarray(values, dtype=spec.dtype).reshape(-1)
            if spec.dtype == "str":
                grp.create_dataset(name, data=data, dtype=numpy_dtype(spec), track_times=False)
            else:  # chunked, for a fletcher32 checksum (HDF5 computes it: tiny datasets)
                grp.create_dataset(name, data=data, dtype=spec.dtype, chunks=(max(len(data), 1),),
                                   maxshape=(None,), fletcher32=True, track_times=False)
        self._h5.attrs["num_frames"] = self._written
        self._h5.attrs["num_clips"] = len(self._clips["sequence_index"])
        self._h5.close()
        self._closed = True
        digest = sha256_file(self.tmp_path)
        meta = metadata_digest(self.tmp_path)
        size = self.tmp_path.stat().st_size
        try:
            if before_publish is not None:
                before_publish()
            publish(self.tmp_path, self.path)
        except BaseException:
            self.tmp_path.unlink(missing_ok=True)
            raise
        self.info = ShardInfo(
            name=self.path.name,
            sha256=digest,
            bytes=size,
            num_frames=self._written,
            num_clips=len(self._clips["sequence_index"]),
            sequences=sorted({int(s) for s in self._clips["sequence_index"]}),
            identities=sorted({int(s) for s in self._clips["identity_index"]}),
            meta_sha256=meta,
        )
        return self.info

    def abort(self) -> None:
        """Drop the partial file; nothing is left under either name."""
        if not self._closed:
            try:
                self._h5.close()
            except Exception:  # noqa: BLE001 - closing a broken file must not mask the cause
                pass
            self._closed = True
        self.tmp_path.unlink(missing_ok=True)

    def __enter__(self) -> ShardWriter:
        return self

    def __exit__(self, exc_type: Any, *_: Any) -> None:
        """An exception in the block aborts (nothing is published); a clean block
        publishes the shard with ``close()`` unless it was closed inside the block."""
        if exc_type is not None:
            self.abort()
        elif not self._closed:
            try:
                self.close()
            except BaseException:
                self.abort()
                raise
