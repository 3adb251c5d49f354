"""The header of one shard, read once when a dataset is opened, and checked before it is trusted.

``read_shard_meta(path, record, manifest)``:

1. the file is a regular, non-empty file;
2. its metadata digest equals the build's record (``record["meta_sha256"]``, when the
   manifest gives one; :mod:`mocagen.shards.integrity`), so nothing below reads damaged
   metadata;
3. schema version, attributes, every dataset of the schema with its dtype and per-frame
   shape, row counts, the clip table (contiguous, inside the frames);
4. the attributes that decide how frames are read, against the manifest, the authority:
   ``split``, ``num_frames`` (and the rows really stored), ``num_clips``, ``height`` and
   ``width`` (manifest ``resolution``), ``channels``, ``schema_version``.

Any failure is one ShardError naming the file, the attribute or dataset, and both values or
what could not be read, ending with the repair text; never an h5py exception.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mocagen.errors import ShardError
from mocagen.files import json_loads
from mocagen.shards.integrity import (
    REBUILD,
    damaged,
    h5py_module,
    metadata_digest,
    read_rows,
    repair_hint,
)
from mocagen.shards.schema import (
    CHANNELS,
    CLIP_FIELDS,
    FRAME_FIELDS,
    GL_ATTRS,
    SCHEMA_VERSION,
    fields_for_channels,
)

_MAX_CLIPS = 10_000_000  # refuse clip tables a damaged header could make huge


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
            raise ShardError(f"{self.path}: attribute {key!r}: expected it (joint names and GL strings are written by "
                             f"every build of this mocagen), found none; {REBUILD}")
        return self.attrs[key]

    @property
    def gl(self) -> dict[str, str]:
        """GL vendor / renderer / version of the context that rendered this shard."""
        return {k: str(self.described(k)) for k in GL_ATTRS}

    @property
    def atlas_version(self) -> int:
        """Chart layout of the shard's U, V (schema ``atlas_version``; 1 where it is absent)."""
        return int(self.attrs.get("atlas_version", 1))


def single_atlas_version(what: str, shards: list[ShardMeta]) -> int:
    """The atlas version all ``shards`` share, or ShardError in one line naming one shard
    of each version found."""
    first: dict[int, Path] = {}
    for s in shards:
        first.setdefault(s.atlas_version, s.path)
    if len(first) > 1:
        found = ", ".join(f"{v} ({p})" for v, p in sorted(first.items()))
        raise ShardError(f"{what}: expected shards of one atlas version (chart layout of U, V), found {found}; {REBUILD}")
    return next(iter(first), 1)


def _value(val: Any) -> Any:
    if isinstance(val, np.ndarray) and val.ndim > 0:  # joint_names, smpl24_index, ...
        if val.dtype.kind in "OSU":
            return tuple(v.decode() if isinstance(v, bytes) else str(v) for v in val.tolist())
        return val
    return val.decode() if isinstance(val, bytes) else val.item() if hasattr(val, "item") else val


_MAX_ATTR_ITEMS = 4096  # joint_names has 58; a damaged dataspace could claim any size
# The attributes that decide how frames are read (checked against the manifest).
FRAME_ATTRS = ("schema_version", "split", "num_frames", "num_clips", "height", "width", "channels")


def _safe_value(fh: Any, key: str, path: Path) -> Any:
    """One attribute, its HDF5 type and dataspace checked before its value is read (a damaged
    type read as is can crash HDF5): a number, a string, or a 1-D array of them."""
    from h5py import h5t

    aid = fh.attrs.get_id(key)
    kind, shape = aid.get_type(), aid.shape
    fits = (isinstance(kind, h5t.TypeStringID)
            or (isinstance(kind, (h5t.TypeIntegerID, h5t.TypeFloatID)) and kind.get_size() in (1, 2, 4, 8)))
    if not fits or len(shape) > 1 or (shape and shape[0] > _MAX_ATTR_ITEMS):
        raise damaged(path, f"attribute {key!r}", f"HDF5 type {type(kind).__name__} of shape {shape}, "
                      f"not a number, a string or a list of up to {_MAX_ATTR_ITEMS} of them")
    return _value(fh.attrs[key])


def safe_attrs(fh: Any, path: Path, keys: tuple[str, ...] | None = None) -> dict[str, Any]:
    """Attributes ``keys`` (all when None) of an open shard, read by :func:`_safe_value`."""
    names = list(fh.attrs) if keys is None else [k for k in keys if k in fh.attrs]
    return {k: _safe_value(fh, k, path) for k in names}


def _attr(attrs: dict[str, Any], key: str, path: Path, kind: type) -> Any:
    if key not in attrs:
        raise ShardError(f"{path}: attribute {key!r}: expected it (schema v{SCHEMA_VERSION}), found none; "
                         f"{repair_hint(path)}")
    val = attrs[key]
    try:
        return kind(val)
    except (TypeError, ValueError):
        raise ShardError(f"{path}: attribute {key!r}: expected {kind.__name__}, found {val!r}; "
                         f"{repair_hint(path)}") from None


def read_shard_meta(path: Path, split_hint: str | None = None, record: dict[str, Any] | None = None,
                    manifest: dict[str, Any] | None = None) -> ShardMeta:
    """Open ``path`` and read its header and clip table, checked as the module docstring says.
    ``record``: the manifest's entry of this shard; ``manifest``: the whole manifest."""
    if path.is_dir() or not path.is_file():
        raise ShardError(f"{path}: expected a shard file, found {'a directory' if path.is_dir() else 'no file'}; "
                         f"{repair_hint(path)}")
    size, recorded = path.stat().st_size, (record or {}).get("bytes")
    if size == 0:
        raise damaged(path, "file", "an empty file (0 bytes)")
    fault = None
    if isinstance(recorded, int) and size != recorded:
        fault = damaged(path, "file", f"{size} bytes, manifest.json records {recorded}"
                        + (" (truncated, or replaced)" if size < recorded else ""))
    want = (record or {}).get("meta_sha256")
    if fault is None and isinstance(want, str):
        try:
            got = metadata_digest(path)
        except Exception as exc:  # noqa: BLE001 - any h5py failure on damaged metadata is the same fault
            got, fault = "", damaged(path, "HDF5 metadata", exc)
        if fault is None and got != want:
            fault = damaged(path, "HDF5 metadata (attributes, dataset headers, chunk index)",
                            f"bytes that differ from the build's record (metadata sha256 {got[:12]}..., "
                            f"manifest.json {want[:12]}...)")
    if fault is not None:
        _explain(path, record, manifest)  # an edited attribute is named with both values
        raise fault
    return _read_checked(path, split_hint, record, manifest)


def _read_checked(path: Path, split_hint: str | None, record: dict[str, Any] | None,
                  manifest: dict[str, Any] | None) -> ShardMeta:
    h5py = h5py_module()
    try:
        with h5py.File(path, "r", locking=False) as fh:
            meta = _shard_meta(fh, path, split_hint)
    except ShardError:
        raise
    except Exception as exc:  # noqa: BLE001 - OSError, KeyError, RuntimeError, ... of a damaged header
        raise damaged(path, "HDF5 header", exc) from None
    check_against_manifest(meta, record, manifest)
    return meta


def _explain(path: Path, record: dict[str, Any] | None, manifest: dict[str, Any] | None) -> None:
    """Metadata that differs from its record: name the attribute when one of FRAME_ATTRS differs
    from the manifest (an edit), reading only those; any failure leaves it to the caller."""
    try:
        with h5py_module().File(path, "r", locking=False) as fh:
            attrs = safe_attrs(fh, path, FRAME_ATTRS)
    except Exception:  # noqa: BLE001 - too damaged to say more than the digest does
        return
    _check_version(attrs, path, repair=True)
    try:
        channels = json_loads(attrs.get("channels", "null"))
    except (TypeError, ValueError):
        channels = attrs.get("channels")
    compare(path, {**attrs, "channels": channels}, record, manifest)


def _check_version(attrs: dict[str, Any], path: Path, repair: bool = False) -> None:
    """Refuse another schema version; ``repair``: the shard also differs from its record, so
    it is damaged or edited rather than written by another mocagen."""
    version = _attr(attrs, "schema_version", path, int)
    if version != SCHEMA_VERSION:
        fix = f"the shard differs from the build's record: {repair_hint(path)}" if repair else REBUILD
        raise ShardError(f"{path}: schema_version {version}, this mocagen reads schema_version {SCHEMA_VERSION}; {fix}")


def _shard_meta(fh: Any, path: Path, split_hint: str | None) -> ShardMeta:
    attrs = safe_attrs(fh, path)
    _check_version(attrs, path)
    height, width = _attr(attrs, "height", path, int), _attr(attrs, "width", path, int)
    channels = _channels(attrs, path)
    if "iuv" not in fh:
        raise ShardError(f"{path}: dataset 'iuv': expected (N, H, W, 3) uint8, found none; {repair_hint(path)}")
    n = int(fh["iuv"].shape[0])
    fields = tuple(f.name for f in fields_for_channels(channels))
    for name in fields:
        _check_dataset(fh, path, name, n, height, width)
    meta = ShardMeta(
        path=path, split=str(attrs.get("split", split_hint or "")), index=int(attrs.get("shard_index", -1)),
        num_frames=n, height=height, width=width, channels=channels, fields=fields, attrs=attrs,
    )  # fmt: skip
    meta.clips = _read_clips(fh, meta)
    return meta


def _channels(attrs: dict[str, Any], path: Path) -> tuple[str, ...]:
    raw = attrs.get("channels", '["iuv"]')
    try:
        channels = json_loads(raw)
    except (TypeError, ValueError):
        channels = None
    if not isinstance(channels, list) or "iuv" not in channels or any(c not in CHANNELS for c in channels):
        raise ShardError(f"{path}: attribute 'channels': expected a JSON list of {list(CHANNELS)} with 'iuv', "
                         f"found {raw!r}; {repair_hint(path)}")
    return tuple(channels)


def _check_dataset(fh: Any, path: Path, name: str, n: int, height: int, width: int) -> None:
    spec = FRAME_FIELDS[name]
    want = (n, *spec.resolved_shape(height, width))
    if name not in fh:
        raise ShardError(f"{path}: dataset {name!r}: expected {want} {spec.dtype} (its channel is in the shard's "
                         f"'channels'), found none; {repair_hint(path)}")
    ds = fh[name]
    if tuple(ds.shape) != want or ds.dtype != np.dtype(spec.dtype):
        raise ShardError(f"{path}: dataset {name!r}: expected {want} {spec.dtype} (rows of 'iuv', 'height', "
                         f"'width'), found {tuple(ds.shape)} {ds.dtype}; {repair_hint(path)}")


def _read_clips(fh: Any, meta: ShardMeta) -> list[Clip]:
    path = meta.path
    if "clips" not in fh:
        raise ShardError(f"{path}: group 'clips': expected it, found none; {repair_hint(path)}")
    g = fh["clips"]
    missing = [k for k in CLIP_FIELDS if k not in g]
    if missing:
        raise ShardError(f"{path}: clips: expected fields {list(CLIP_FIELDS)}, missing {missing}; {repair_hint(path)}")
    count = int(g["frame_start"].shape[0])
    if count > _MAX_CLIPS or any(g[k].shape != (count,) for k in CLIP_FIELDS):
        raise ShardError(f"{path}: clips: expected {count} rows in each of {list(CLIP_FIELDS)} (at most {_MAX_CLIPS}), "
                         f"found {[g[k].shape for k in CLIP_FIELDS]}; {repair_hint(path)}")
    cols = {k: read_rows(fh, path, f"clips/{k}", ()) for k in CLIP_FIELDS}
    clips, expect = [], 0
    for i in range(count):
        row, num = int(cols["frame_start"][i]), int(cols["num_frames"][i])
        if row != expect or num < 0 or row + num > meta.num_frames:
            raise ShardError(f"{path}: clips[{i}]: expected frames from row {expect} within 0..{meta.num_frames}, "
                             f"found rows {row}..{row + num}; {repair_hint(path)}")
        expect = row + num
        sid, iid = cols["sequence_id"][i], cols["identity_id"][i]
        clips.append(Clip(
            split=meta.split, shard=path.name, row=row, start=row, num_frames=num,
            sequence_index=int(cols["sequence_index"][i]), identity_index=int(cols["identity_index"][i]),
            sequence_id=sid.decode() if isinstance(sid, bytes) else str(sid),
            identity_id=iid.decode() if isinstance(iid, bytes) else str(iid),
        ))  # fmt: skip
    if expect != meta.num_frames:
        raise ShardError(f"{path}: clips: expected clips covering its {meta.num_frames} frames, found {expect}; "
                         f"{repair_hint(path)}")
    return clips


def check_against_manifest(meta: ShardMeta, record: dict[str, Any] | None, manifest: dict[str, Any] | None) -> None:
    """Refuse a shard whose frame-reading attributes differ from the rows it stores or from the
    manifest (the authority): one ShardError naming the file, the attribute and both values."""
    a = meta.attrs
    for key, stored in (("num_frames", meta.num_frames), ("num_clips", len(meta.clips))):
        if _plain(a.get(key, stored)) != stored:
            raise ShardError(f"{meta.path}: attribute {key!r}: expected {stored} (the rows stored), found {a[key]!r}; "
                             f"{repair_hint(meta.path)}")
    values = {"split": meta.split, "num_frames": meta.num_frames, "num_clips": len(meta.clips),
              "schema_version": a.get("schema_version"), "channels": list(meta.channels),
              "width": meta.width, "height": meta.height}
    compare(meta.path, values, record, manifest)


def compare(path: Path, values: dict[str, Any], record: dict[str, Any] | None, manifest: dict[str, Any] | None) -> None:
    """ShardError for the first of FRAME_ATTRS in ``values`` that differs from the manifest's
    entry ``record`` or top level ``manifest``; keys the manifest lacks are not compared."""
    rec, doc = record or {}, manifest or {}
    res = doc.get("resolution")
    want = {"split": rec.get("split"), "num_frames": rec.get("num_frames"), "num_clips": rec.get("num_clips"),
            "schema_version": doc.get("schema_version"), "channels": doc.get("channels"),
            "width": res[0] if isinstance(res, list) and len(res) == 2 else None,
            "height": res[1] if isinstance(res, list) and len(res) == 2 else None}
    for key in FRAME_ATTRS:
        got = _plain(values.get(key))
        if want[key] is not None and key in values and got != want[key]:
            raise ShardError(f"{path}: attribute {key!r}: expected {want[key]!r} (manifest.json), found "
                             f"{got!r} in the shard; the shard or the manifest was changed after the build: "
                             f"{repair_hint(path)}")


def _plain(value: Any) -> Any:
    """An attribute value comparable with ``==`` to JSON (arrays as lists)."""
    return value.tolist() if isinstance(value, np.ndarray) else list(value) if isinstance(value, tuple) else value
