"""What protects a shard's bytes, and the texts that say how to repair a dataset.

Chunk payloads carry HDF5's fletcher32 checksum (schema), verified by HDF5 on every read.
The rest of the file, the HDF5 metadata (superblock, object headers with the attributes,
datatypes, dataspaces and filter pipelines, chunk indexes, heaps holding the strings),
carries no checksum in the file format shards use, and a changed byte there does not
always fail: a chunk index can point a row at another chunk whose checksum is fine, a
datatype can flip its byte order. So the writer records a digest of it:

``metadata_digest(path)`` is the sha256 of (a) every dataset's name and chunk layout (per
chunk: logical offset, file offset, stored size, filter mask) and (b) every byte of the
file outside the chunk payloads. The writer records it as ``ShardInfo.meta_sha256`` (in
``manifest.json`` and the shard's ``NAME.h5.json``); the reader compares it before it
trusts anything in the header. Metadata by the digest, chunk payloads by fletcher32: any
single changed byte anywhere in a shard is refused with :func:`damaged`'s one line.
:func:`fletcher32` is HDF5's chunk checksum, for the chunks the writer encodes itself.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any

import numpy as np

from mocagen.errors import ShardError, first_line

# How to repair a damaged or incomplete dataset (the reader, inspect, preview, validate, the trainer);
# ``repair_hint`` fills in OUT.
REPAIR = ("repair: run 'mocagen build RECIPE --set output.dir={out}' again with the recipe that built it "
          "({out}/plan/recipe.json is its resolved form): shards missing or differing from their record "
          "are rendered again, byte-identical; the others are kept")
# What to do with an intact dataset another mocagen wrote (another schema version, shards of
# several atlas versions, shards without the self-description attributes this mocagen writes).
REBUILD = "rebuild the dataset with this mocagen or read it with the version that wrote it"


# Fletcher-32 as HDF5 computes it (H5_checksum_fletcher32): 16-bit big-endian words, an odd
# last byte as the high byte of a last word, both sums mod 65535 with 0 kept for all-zero
# input and 65535 for other multiples of 65535; HDF5 appends it little-endian.
_F32_BLOCK = 1 << 20  # words per partial sum: products < 2**32, sums < 2**52


def fletcher32(data: bytes | memoryview) -> int:
    """HDF5's fletcher32 checksum of ``data`` (the 4 bytes its filter appends, as an int)."""
    a = np.frombuffer(data, np.uint8)
    if len(a) % 2:
        a = np.concatenate([a, np.zeros(1, np.uint8)])
    w = (a[0::2].astype(np.int64) << 8) | a[1::2]
    m = len(w)
    if m == 0 or not w.any():
        return 0
    s1 = int(w.sum()) % 65535
    s2 = 0  # sum over i of the prefix sums = sum_j w_j * (m - j)
    for lo in range(0, m, _F32_BLOCK):
        weights = np.arange(m - lo, max(m - lo - _F32_BLOCK, 0), -1, dtype=np.int64) % 65535
        s2 = (s2 + int(np.dot(w[lo : lo + _F32_BLOCK], weights))) % 65535
    return ((s2 or 65535) << 16) | (s1 or 65535)


def h5py_module() -> Any:
    """h5py, with hdf5plugin's filters (Zstd) registered; plain gzip/lzf shards read without them."""
    import h5py

    try:
        import hdf5plugin  # noqa: F401
    except ImportError:  # pragma: no cover - hdf5plugin is a core dependency
        pass
    return h5py


def repair_hint(path: str | os.PathLike[str] | None = None) -> str:
    """REPAIR with OUT filled in from a shard path (``OUT/shards/NAME.h5``) or a dataset dir."""
    out = "OUT"
    if path is not None:
        p = Path(path)
        out = str(p.parent.parent if p.parent.name == "shards" else p)
    return REPAIR.format(out=out)


def damaged(path: str | os.PathLike[str], what: str, exc: BaseException | str) -> ShardError:
    """The one-line error of a shard whose stored bytes do not read back as written:
    ``PATH: WHAT: expected intact data, found ...; repair: ...``."""
    if isinstance(exc, str):
        found = exc
    else:
        found = f"bytes that do not decode ({type(exc).__name__}: {first_line(exc)[:200]})"
    return ShardError(f"{path}: {what}: expected intact data, found {found}; {repair_hint(path)}")


def chunk_damaged(path: str | os.PathLike[str], what: str, exc: BaseException) -> ShardError:
    """``damaged`` for a data read: the chunk failed its fletcher32 checksum or its codec."""
    return damaged(path, what, f"a chunk that fails its fletcher32 checksum or does not decode "
                               f"(HDF5: {first_line(exc)[:200]})")


def _chunk_layout(fh: Any) -> tuple[bytes, list[tuple[int, int]]]:
    """(layout bytes to hash, sorted (start, end) byte ranges of every chunk payload)."""
    import h5py

    names: list[str] = []
    fh.visit_links(names.append)
    layout, ranges = bytearray(), []
    for name in sorted(names):
        obj = fh.get(name)
        layout += f"{name}\0".encode()
        if not isinstance(obj, h5py.Dataset) or obj.chunks is None:
            continue
        rows: list[Any] = []
        obj.id.chunk_iter(rows.append)
        for c in rows:
            offset, at, size, mask = tuple(c.chunk_offset), c.byte_offset, c.size, c.filter_mask
            layout += f"{offset} {at} {size} {mask}\n".encode()
            ranges.append((at, at + size))
    return bytes(layout), sorted(ranges)


def metadata_digest(path: str | os.PathLike[str]) -> str:
    """Hex sha256 of a shard's chunk layout and of every byte outside its chunk payloads.

    Raises whatever h5py raises on a file it cannot parse (callers turn it into ``damaged``).
    """
    import h5py  # no filter is decoded here

    with h5py.File(path, "r", locking=False) as fh:
        layout, ranges = _chunk_layout(fh)
    h = hashlib.sha256(layout)
    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        pos = 0
        for start, end in [*ranges, (size, size)]:
            if start > pos:
                f.seek(pos)
                h.update(f.read(start - pos))
            pos = max(pos, end)
    h.update(str(size).encode())
    return h.hexdigest()


def read_rows(fh: Any, path: str | os.PathLike[str], name: str, rows: Any) -> Any:
    """``fh[name][rows]`` as a numpy array; a chunk that fails its checksum or codec, or a
    dataset header that does not read, is :func:`chunk_damaged` naming file, dataset and rows."""
    try:
        return np.asarray(fh[name][rows])
    except Exception as exc:  # noqa: BLE001 - OSError (fletcher32), KeyError, RuntimeError of damaged bytes
        where = "" if rows == () else f" rows {rows.start}..{rows.stop - 1}" if isinstance(rows, slice) else f" row {rows}"
        raise chunk_damaged(path, f"dataset {name!r}{where}", exc) from None
