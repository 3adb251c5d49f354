"""Shards: the HDF5 files a build writes (schema, writer) and reads (reader).

numpy + h5py (+ hdf5plugin for Zstd) only. ``mocagen.shards.schema`` documents every
dataset; ``mocagen.shards.writer`` writes shards atomically; ``mocagen.shards.reader``
opens dataset directories (h5py is imported when a shard is first opened, so
``import mocagen.shards`` stays cheap).
"""

from __future__ import annotations

from mocagen.shards.reader import (
    Clip,
    Dataset,
    ShardMeta,
    SplitReader,
    open_dataset,
    read_shard_meta,
)
from mocagen.shards.schema import CLIP_FIELDS, FRAME_FIELDS, SCHEMA_VERSION, shard_name

__all__ = [
    "CLIP_FIELDS", "FRAME_FIELDS", "SCHEMA_VERSION", "Clip", "Dataset", "ShardMeta", "SplitReader", "open_dataset",
    "read_shard_meta", "shard_name",
]  # fmt: skip
