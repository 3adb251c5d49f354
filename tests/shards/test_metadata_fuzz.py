"""A smoke shard damaged one byte at a time, metadata included: every reader ends in correct
data or one ShardError naming the shard and the repair, never a traceback or a wrong frame.

The readers run in one child process (tests/shards/fuzz_readers.py) so that a crash in
HDF5 would show as the offset it started and never finished.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections import Counter
from pathlib import Path

import h5py
import pytest

pytestmark = pytest.mark.gl

ROOT = Path(__file__).resolve().parents[2]
SHARD = "test-00000.h5"  # 8 frames, 213 KB of which ~100 KB HDF5 metadata


def chunk_ranges(path: Path) -> list[tuple[int, int, str]]:
    """(start, end, dataset) of every chunk payload, in file order."""
    ranges: list[tuple[int, int, str]] = []
    with h5py.File(path, "r") as f:
        def visit(name: str, obj: object) -> None:
            if isinstance(obj, h5py.Dataset) and obj.chunks:
                obj.id.chunk_iter(lambda c: ranges.append((c.byte_offset, c.byte_offset + c.size, name)))
        f.visititems(visit)
    return sorted(ranges)


def fuzz_offsets(path: Path) -> tuple[list[int], dict[int, str]]:
    """(metadata offsets, chunk payload offset -> dataset): the first 8 KiB (superblock, root
    group, attributes, the global heap of the strings) every 53 bytes, the rest of the metadata
    (object headers, chunk B-trees, the id strings) every 1201, the middle byte of every chunk."""
    chunks = chunk_ranges(path)
    size = path.stat().st_size
    meta: list[int] = []
    pos = 0
    for start, end, _name in [*chunks, (size, size, "")]:
        meta += range(pos, start)
        pos = max(pos, end)
    picked = [o for o in meta if o < 8192][::53] + [o for o in meta if o >= 8192][::1201]
    return picked, {(a + b) // 2: name for a, b, name in chunks}


def test_every_reader_refuses_or_reads_right(smoke_build: Path, tmp_path: Path) -> None:
    path = smoke_build / "shards" / SHARD
    meta, data = fuzz_offsets(path)
    assert len(meta) > 200 and len(data) > 20
    log = tmp_path / "fuzz.jsonl"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), *sys.path])}
    proc = subprocess.run([sys.executable, str(ROOT / "tests" / "shards" / "fuzz_readers.py"), str(smoke_build), SHARD,
                           json.dumps(meta + list(data)), str(log)], capture_output=True, text=True, env=env, timeout=600)
    lines = [json.loads(line) for line in log.read_text().splitlines()]
    started = [d["offset"] for d in lines if d.get("start")]
    assert proc.returncode == 0, f"child died at offset {started[-1] if started else None}: {proc.stderr[-2000:]}"
    results = [d for d in lines if not d.get("start")]
    assert len(results) == 5 * (len(meta) + len(data))
    bad = [d for d in results if d["outcome"].startswith("bad")]
    assert not bad, bad[:5]
    count = Counter((d["reader"], d["offset"] in data, d["outcome"]) for d in results)
    # A changed metadata byte is refused by every reader, at open.
    for reader in ("reader", "inspect", "preview", "train"):
        assert count[(reader, False, "error")] == len(meta), (reader, count)
    assert count[("validate", False, "findings")] == len(meta)
    # A changed chunk byte: refused by every reader that reads that chunk (the reader and
    # validate read them all); inspect reads only the clip tables' and otherwise gives the
    # intact summary.
    assert count[("reader", True, "error")] == len(data)
    assert count[("validate", True, "findings")] == len(data)
    clip_chunks = sum(name.startswith("clips/") for name in data.values())
    assert clip_chunks == 4
    assert count[("inspect", True, "error")] == clip_chunks
    assert count[("inspect", True, "ok")] == len(data) - clip_chunks
    print(sorted(count.items()))
