"""Write one shard: whole clips appended frame-contiguously, atomically published.

``ShardWriter(path, height=, width=, channels=, compression=, attrs=)`` writes
``path + ".incomplete"``; ``close()`` flushes, fsyncs, hashes and renames it to
``path``, so a file under its final name is always complete. ``abort()`` removes
the partial file. Frames are buffered and written in whole chunks, so every
HDF5 chunk is compressed exactly once (no chunk-cache thrash) and the bytes are
the same whatever the order of calls that produced the same frames.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mocagen.errors import ShardError
from mocagen.shards.schema import (
    CLIP_FIELDS,
    DEFAULT_COMPRESSION,
    INCOMPLETE_SUFFIX,
    SCHEMA_VERSION,
    Compression,
    FieldSpec,
    fields_for_channels,
    numpy_dtype,
)

# Chunk cache per dataset while writing; whole-chunk writes need little, reads of a
# full chunk of 512x512 IUV need 12 MiB.
_RDCC_NBYTES = 64 << 20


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


def filter_kwargs(compression: Compression, image: bool) -> dict[str, Any]:
    """h5py ``create_dataset`` keyword arguments of a codec."""
    if compression.codec == "zstd":
        import hdf5plugin

        kw: dict[str, Any] = dict(hdf5plugin.Zstd(clevel=compression.level))
    elif compression.codec == "gzip":
        kw = {"compression": "gzip", "compression_opts": compression.level}
    elif compression.codec == "lzf":
        kw = {"compression": "lzf"}
    elif compression.codec == "none":
        return {}
    else:
        raise ShardError(f"output.compression.codec: expected zstd, gzip, lzf or none, found {compression.codec!r}")
    if not image and compression.gt_shuffle:
        kw["shuffle"] = True
    return kw


def sha256_file(path: str | os.PathLike[str], block: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while chunk := fh.read(block):
            h.update(chunk)
    return h.hexdigest()


def fsync_dir(path: str | os.PathLike[str]) -> None:
    """fsync a directory so a rename inside it survives a crash (no-op where unsupported)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


class ShardWriter:
    """Append clips to a new shard file.

    Args:
        path: final path (``.../train-00000.h5``); writing goes to ``path.incomplete``.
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
        self.tmp_path = self.path.with_name(self.path.name + INCOMPLETE_SUFFIX)
        self.height, self.width = int(height), int(width)
        self.channels = tuple(channels)
        self.compression = compression
        self.fields: list[FieldSpec] = fields_for_channels(self.channels)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.tmp_path.unlink(missing_ok=True)
        self._h5 = h5py.File(self.tmp_path, "w", rdcc_nbytes=_RDCC_NBYTES, locking=False)
        base = {
            "schema_version": SCHEMA_VERSION,
            "mocagen_version": __version__,
            "height": self.height,
            "width": self.width,
            "channels": json.dumps(list(self.channels)),
            "compression": json.dumps(asdict(compression), sort_keys=True),
        }
        for key, val in {**base, **(attrs or {})}.items():
            self._h5.attrs[key] = val
        self._datasets = {f.name: self._create(f) for f in self.fields}
        self._pending: dict[str, list[np.ndarray]] = {f.name: [] for f in self.fields}
        self._pending_frames = 0
        self._written = 0
        self._clips: dict[str, list[Any]] = {name: [] for name in CLIP_FIELDS}
        self._closed = False
        self._open_clip: dict[str, Any] | None = None

    def set_attrs(self, **attrs: Any) -> None:
        """Set file attributes (before close)."""
        for key, val in attrs.items():
            self._h5.attrs[key] = val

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

    def _flush(self, final: bool) -> None:
        """Write each field's buffered frames in whole multiples of its chunk length."""
        for spec in self.fields:
            pending = self._pending[spec.name]
            have = sum(len(p) for p in pending)
            step = self.compression.chunk_frames if spec.is_image else self.compression.gt_chunk_frames
            count = have if final else (have // step) * step
            if count == 0:
                continue
            data = np.concatenate(pending) if len(pending) > 1 else pending[0]
            ds = self._datasets[spec.name]
            lo = ds.shape[0]
            ds.resize(lo + count, axis=0)
            ds[lo : lo + count] = data[:count]
            self._pending[spec.name] = [data[count:]] if count < len(data) else []
        self._written = self._datasets["iuv"].shape[0]
        self._pending_frames = sum(len(p) for p in self._pending["iuv"])

    def close(self) -> ShardInfo:
        """Finish the file, fsync, hash and rename to the final name."""
        if self._open_clip is not None:
            raise ShardError(f"{self.path}: close with a clip still open")
        self._flush(final=True)
        grp = self._h5.create_group("clips", track_order=False)
        for name, spec in CLIP_FIELDS.items():
            values = self._clips[name]
            data = np.array(values, dtype=object) if spec.dtype == "str" else np.asarray(values, dtype=spec.dtype).reshape(-1)
            grp.create_dataset(name, data=data, dtype=numpy_dtype(spec) if spec.dtype == "str" else spec.dtype,
                               track_times=False)
        self._h5.attrs["num_frames"] = self._written
        self._h5.attrs["num_clips"] = len(self._clips["sequence_index"])
        self._h5.close()
        self._closed = True
        with open(self.tmp_path, "rb+") as fh:
            os.fsync(fh.fileno())
        digest = sha256_file(self.tmp_path)
        size = self.tmp_path.stat().st_size
        os.replace(self.tmp_path, self.path)
        fsync_dir(self.path.parent)
        return ShardInfo(
            name=self.path.name,
            sha256=digest,
            bytes=size,
            num_frames=self._written,
            num_clips=len(self._clips["sequence_index"]),
            sequences=sorted({int(s) for s in self._clips["sequence_index"]}),
            identities=sorted({int(s) for s in self._clips["identity_index"]}),
        )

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
        if exc_type is not None:
            self.abort()
