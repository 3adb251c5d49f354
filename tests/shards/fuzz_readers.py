"""Child process of test_metadata_fuzz: every reader of a shard on one damaged copy per offset.

``python fuzz_readers.py DATASET SHARD OFFSETS_JSON LOG`` copies DATASET, and for each
offset flips that byte of SHARD (every bit on odd offsets, one bit on even ones) and runs
each reader on the copy: the reader (open_dataset, read, read_many, read_clip), inspect's
summary, validate, preview's frame picking, the trainer's ShardDataset. One JSON line per
(offset, reader) goes to LOG as it finishes: ``ok`` (the reader gave exactly what it gives
on the intact dataset), ``error`` (one ShardError line naming the shard and the repair),
``findings`` (validate reported failed checks naming the shard and the repair) or
``bad`` (anything else: wrong data, another exception, a multi-line message). A crash
leaves a ``start`` line without its result.
"""

from __future__ import annotations

import json
import shutil
import sys
import tempfile
import traceback
from pathlib import Path
from typing import Any

import numpy as np

from mocagen.errors import ShardError


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return isinstance(b, (list, tuple)) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if hasattr(a, "shape"):
        x, y = np.asarray(a), np.asarray(b)
        return x.shape == y.shape and x.dtype == y.dtype and np.array_equal(x, y, equal_nan=x.dtype.kind == "f")
    return bool(a == b)


def read_all(root: Path) -> Any:
    from mocagen.shards import open_dataset

    ds = open_dataset(root)
    out = {}
    for name in ds.splits:
        split = ds[name]
        idx = list(range(len(split)))
        out[name] = {"many": split.read_many(idx), "one": [split.read(i) for i in idx[::3]],
                     "clips": [(c, split.read_clip(c)) for c in split.clips()], "names": split.joint_names}
    ds.close()
    return out


def summary(root: Path) -> Any:
    from mocagen.report.summary import dataset_summary

    return dataset_summary(root)


def preview_frames(root: Path) -> Any:
    from mocagen.cli.preview import _dataset_frames

    frames, _template, _ctx = _dataset_frames(root, 6, None)
    return frames


def train_items(root: Path) -> Any:
    from mocagen.shards import open_dataset
    from mocagen.train.data import ShardDataset

    split = open_dataset(root)["test"]
    items = ShardDataset(split, TEMPLATE[0], input_res=64, render_res=16, num_correspondences=16).__getitems__(
        list(range(len(split))))
    return [{k: v.numpy() for k, v in item.items()} for item in items]


READERS = {"reader": read_all, "inspect": summary, "preview": preview_frames, "train": train_items}
TEMPLATE: list[Any] = []


def _outcome(fn: Any, root: Path, shard: Path, want: Any) -> str:
    try:
        got = fn(root)
    except ShardError as exc:
        msg = str(exc)
        ok = "\n" not in msg and str(shard) in msg and "mocagen build" in msg
        return "error" if ok else f"bad: unclear ShardError {msg[:300]!r}"
    except Exception:  # noqa: BLE001 - the point of the test
        return "bad: " + traceback.format_exc(limit=3)[-600:]
    return "ok" if _same(want, got) else "bad: wrong data"


def _validate(root: Path, shard: Path) -> str:
    from mocagen.qa.checks import validate_dataset

    try:
        findings = validate_dataset(root, sample=2)
    except ShardError as exc:
        return "error" if "\n" not in str(exc) and "mocagen build" in str(exc) else f"bad: {exc}"
    except Exception:  # noqa: BLE001
        return "bad: " + traceback.format_exc(limit=3)[-600:]
    failed = [f for f in findings if not f.ok]
    if not failed:
        return "bad: validate passed a damaged shard"
    named = any(shard.name in f.detail and "mocagen build" in f.detail for f in failed)
    return "findings" if named else f"bad: findings do not name the shard: {[f.line() for f in failed]}"


def main() -> None:
    src, shard_name, offsets, log = Path(sys.argv[1]), sys.argv[2], json.loads(sys.argv[3]), Path(sys.argv[4])
    from mocagen.body.template import default_template_path, load_template
    from mocagen.qa.checks import find_template
    from mocagen.shards.reader import read_manifest

    TEMPLATE.append(find_template(src, read_manifest(src)) or load_template(default_template_path()))
    work = Path(tempfile.mkdtemp(prefix="fuzz-")) / "ds"
    shutil.copytree(src, work)
    shard = work / "shards" / shard_name
    intact = shard.read_bytes()
    want = {name: fn(work) for name, fn in READERS.items()}
    with open(log, "a") as fh:
        for off in offsets:
            fh.write(json.dumps({"offset": off, "start": True}) + "\n")
            fh.flush()
            damaged = bytearray(intact)
            damaged[off] ^= 0xFF if off % 2 else 1 << (off // 2 % 8)
            shard.write_bytes(bytes(damaged))
            for name, fn in READERS.items():
                fh.write(json.dumps({"offset": off, "reader": name, "outcome": _outcome(fn, work, shard, want[name])}) + "\n")
            fh.write(json.dumps({"offset": off, "reader": "validate", "outcome": _validate(work, shard)}) + "\n")
            fh.flush()
    shard.write_bytes(intact)
    shutil.rmtree(work.parent)


if __name__ == "__main__":
    main()
