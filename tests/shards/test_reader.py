"""mocagen.shards.reader on a tiny dataset written with the shard writer."""

from __future__ import annotations

import json
import multiprocessing as mp
import pickle
import shutil
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "train"))
from train_fakes import synthetic_template, write_fake_dataset  # noqa: E402

from mocagen.errors import ShardError  # noqa: E402
from mocagen.shards import SCHEMA_VERSION, open_dataset  # noqa: E402


@pytest.fixture(scope="module")
def fake_root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("ds")
    return write_fake_dataset(root, synthetic_template(nseg=8, nring=4), {"train": 3, "test": 2}, frames=5, size=32)


def test_splits_counts_and_clips(fake_root):
    ds = open_dataset(fake_root)
    assert ds.splits == ["test", "train"]
    train, test = ds["train"], ds["test"]
    assert (len(train), len(test)) == (15, 10)
    assert [len(s.shards) for s in (train, test)] == [2, 1]
    clips = train.clips()
    assert [c.start for c in clips] == [0, 5, 10]  # third clip lives in the second shard, row 0
    assert clips[2].row == 0 and clips[2].shard == "train-00001.h5"
    seqs = {c.sequence_id for c in train.clips()} & {c.sequence_id for c in test.clips()}
    assert not seqs
    assert train.image_size == (32, 32)


def test_random_access_matches_clip_reads(fake_root):
    train = open_dataset(fake_root)["train"]
    clip = train.clips()[2]
    block = train.read_clip(clip)
    frame = train[clip.start + 3]
    for name in ("iuv", "pose", "joints2d", "face_id"):
        np.testing.assert_array_equal(frame[name], block[name][3])
    assert frame["iuv"].shape == (32, 32, 3) and frame["iuv"].dtype == np.uint8
    assert frame["pose"].shape == (58, 3) and frame["pose"].dtype == np.float32
    assert int(frame["sequence_index"]) == clip.sequence_index
    assert int(frame["frame_index"]) == 3
    np.testing.assert_array_equal(train[-1]["pose"], train[14]["pose"])
    with pytest.raises(IndexError):
        train[15]
    with pytest.raises(ShardError, match="not in this split"):
        train.read(0, ["nonexistent"])
    sub = train.read(4, ["pose"])
    assert set(sub) == {"pose", "index"}


def test_stored_bytes_sum_every_shards_field(fake_root, tmp_path):
    ds = open_dataset(fake_root)
    stored = ds.stored_bytes()
    want: dict[str, int] = {}
    for path in sorted((fake_root / "shards").glob("*.h5")):
        with h5py.File(path, "r") as f:
            for name, d in f.items():
                if isinstance(d, h5py.Dataset):
                    want[name] = want.get(name, 0) + d.id.get_storage_size()
    assert stored == want and {"iuv", "pose", "joints2d"} <= set(stored)
    assert 0 < sum(stored.values()) < sum(p.stat().st_size for p in (fake_root / "shards").glob("*.h5"))
    ds.close()
    copy = tmp_path / "copy"
    shutil.copytree(fake_root, copy)
    opened = open_dataset(copy)
    (copy / "shards" / "train-00001.h5").write_bytes(b"not hdf5")  # replaced after it was opened
    with pytest.raises(ShardError, match=r"train-00001\.h5: HDF5 header: expected intact data.*repair: "):
        opened.stored_bytes()


def test_schema_version_mismatch_names_both(fake_root, tmp_path):
    root = tmp_path / "old"
    shutil.copytree(fake_root, root)
    with h5py.File(root / "shards" / "test-00000.h5", "r+") as fh:
        fh.attrs["schema_version"] = 99
    with pytest.raises(ShardError) as err:
        open_dataset(root)
    msg = str(err.value)
    assert "schema_version 99" in msg and f"reads schema_version {SCHEMA_VERSION}" in msg and "test-00000.h5" in msg


def test_missing_manifest_and_missing_shard(fake_root, tmp_path):
    with pytest.raises(ShardError, match="manifest"):
        open_dataset(tmp_path)
    (tmp_path / "t.yaml").write_text("seed: 1\n")
    with pytest.raises(ShardError, match=r"t.yaml: expected a dataset directory \(a finished 'mocagen build' output\), found a file$"):
        open_dataset(tmp_path / "t.yaml")
    root = tmp_path / "partial"
    shutil.copytree(fake_root, root)
    (root / "shards" / "train-00001.h5").unlink()
    with pytest.raises(ShardError, match="missing"):
        open_dataset(root)
    m = json.loads((root / "manifest.json").read_text())
    assert len(m["shards"]) == 3


@pytest.mark.parametrize(("edit", "words"), [
    (lambda m: m.pop("format"), "format: expected 'mocagen-dataset', found None; repair: "),
    (lambda m: m.update(shards={"train-00000.h5": {}}), "shards: expected a list of shard entries with a 'name'"),
    (lambda m: m.update(schema_version=99), "schema_version 99, this mocagen reads schema_version 1; rebuild the "
                                            "dataset with this mocagen or read it with the version that wrote it"),
])
def test_open_dataset_reads_the_manifest_through_read_manifest(fake_root, tmp_path, edit, words):
    from mocagen.shards.reader import read_manifest

    root = tmp_path / "ds"
    shutil.copytree(fake_root, root)
    m = json.loads((root / "manifest.json").read_text())
    edit(m)
    (root / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(ShardError) as opened:
        open_dataset(root)
    with pytest.raises(ShardError) as read:
        read_manifest(root)
    assert str(opened.value) == str(read.value) and str(opened.value).startswith(f"{root / 'manifest.json'}: ")
    assert words in str(opened.value)


def test_split_and_dataset_read_self_description_the_same_way(fake_root):
    """Shards without the skeleton attributes (the fakes write none): every property of
    SplitReader and Dataset fails with the same line naming the first shard."""
    ds = open_dataset(fake_root)
    first = ds["test"].shards[0].path
    for name in ("joint_names", "smpl24_index", "lsp14_names", "coco17_names"):
        errors = []
        for owner in (ds, ds["test"]):
            with pytest.raises(ShardError) as err:
                getattr(owner, name)
            errors.append(str(err.value))
        assert errors[0] == errors[1] == (
            f"{first}: attribute {name!r}: expected it (joint names and GL strings are written by every build of this "
            "mocagen), found none; rebuild the dataset with this mocagen or read it with the version that wrote it")


def _worker_sum(args):
    split, idx = args
    return float(split[idx]["pose"].sum())


def test_safe_across_processes(fake_root):
    train = open_dataset(fake_root)["train"]
    expect = [float(train[i]["pose"].sum()) for i in range(len(train))]  # opens handles in the parent
    assert train._handles
    clone = pickle.loads(pickle.dumps(train))
    assert clone._handles == {}
    for method in ("fork", "spawn"):
        with mp.get_context(method).Pool(2) as pool:
            got = pool.map(_worker_sum, [(train, i) for i in range(len(train))])
        np.testing.assert_allclose(got, expect)
