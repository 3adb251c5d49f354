"""Shards: the HDF5 files a build writes (schema, writer) and reads (reader).

numpy + h5py (+ hdf5plugin for Zstd) only. ``mocagen.shards.schema`` documents every
dataset; ``mocagen.shards.writer`` writes shards atomically; the reader
(``mocagen.shards.reader``) opens dataset directories. Names of the reader are
forwarded lazily so ``import mocagen.shards`` stays cheap.
"""

from __future__ import annotations

from typing import Any

from mocagen.shards.schema import CLIP_FIELDS, FRAME_FIELDS, SCHEMA_VERSION, shard_name

__all__ = ["CLIP_FIELDS", "FRAME_FIELDS", "SCHEMA_VERSION", "shard_name"]


def __getattr__(name: str) -> Any:
    # Reader API (open_dataset, ...) lives in mocagen.shards.reader, written separately.
    if name.startswith("_"):
        raise AttributeError(name)
    import importlib

    try:
        reader = importlib.import_module("mocagen.shards.reader")
    except ModuleNotFoundError as exc:
        raise AttributeError(f"mocagen.shards has no attribute {name!r} (no reader: {exc})") from exc
    try:
        return getattr(reader, name)
    except AttributeError:
        raise AttributeError(f"mocagen.shards has no attribute {name!r}") from None
