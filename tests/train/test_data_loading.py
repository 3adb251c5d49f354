"""Batched shard reads, cheap part masks and the chunk-run sampler of the trainer's loader."""

from __future__ import annotations

import os
import pickle
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from mocagen.shards.reader import open_dataset
from mocagen.train.data import AugmentConfig, ChunkRunSampler, ShardDataset, part_masks


def test_read_many_equals_single_reads(fake_dataset):
    split = open_dataset(fake_dataset)["train"]
    assert len(split.shards) >= 2
    idx = [len(split) - 1, 0, 5, 5, 30, 1, len(split) // 2, -2]
    many = split.read_many(idx, ["iuv", "pose", "face_id", "joints_vis"])
    for j, i in enumerate(idx):
        one = split.read(i, ["iuv", "pose", "face_id", "joints_vis"])
        for k in ("iuv", "pose", "face_id", "joints_vis"):
            np.testing.assert_array_equal(many[k][j], one[k])
        assert many["index"][j] == one["index"]
    assert many["iuv"].dtype == np.uint8 and many["iuv"].shape == (len(idx), *split.image_size, 3)
    pickle.loads(pickle.dumps(split))  # the cache of open datasets is not pickled
    with pytest.raises(Exception, match="not in this split"):
        split.read_many([0], ["nope"])


def test_part_masks_by_bincount_equal_the_one_hot_block_mean():
    rng = np.random.default_rng(0)
    labels = rng.integers(0, 25, size=(64, 64)).astype(np.uint8)
    onehot = (labels[..., None] == np.arange(25)).astype(np.float32)
    ref = onehot.reshape(16, 4, 16, 4, 25).mean((1, 3)).transpose(2, 0, 1)
    out = part_masks(labels, 16)
    assert out.dtype == np.float32 and out.shape == (25, 16, 16)
    np.testing.assert_allclose(out, ref, atol=1e-6)
    odd = part_masks(labels, 24)  # 64 / 24 is not whole: exact area weights, still a distribution
    ref = np.stack([cv2.resize(onehot[..., p], (24, 24), interpolation=cv2.INTER_AREA) for p in range(25)])
    np.testing.assert_allclose(odd, ref, atol=1e-5)
    np.testing.assert_allclose(odd.sum(0), 1.0, atol=1e-5)


def test_getitems_equals_getitem_and_the_loader_uses_it(fake_dataset, synth_template):
    split = open_dataset(fake_dataset)["train"]
    ds = ShardDataset(split, synth_template, input_res=32, render_res=16, num_correspondences=50,
                      augment=AugmentConfig(occlusion_prob=0.5), seed=3)  # fmt: skip
    idx = [7, 2, 40, 2, 13]
    batch = ds.__getitems__(idx)
    for item, i in zip(batch, idx, strict=True):
        single = ds[i]
        assert item.keys() == single.keys()
        for k in item:
            torch.testing.assert_close(item[k], single[k], rtol=0, atol=0)
    calls = []
    orig = ds.__getitems__
    ds.__getitems__ = lambda ii: calls.append(list(ii)) or orig(ii)
    loader = torch.utils.data.DataLoader(ds, batch_size=4, shuffle=False)
    first = next(iter(loader))
    assert calls == [[0, 1, 2, 3]] and first["image"].shape == (4, 3, 32, 32)


def test_chunk_run_sampler_covers_every_frame_in_aligned_random_runs(fake_dataset, synth_template):
    split = open_dataset(fake_dataset)["train"]
    ds = ShardDataset(split, synth_template, input_res=32, render_res=16)
    s = ChunkRunSampler(ds, run=4, seed=1)
    order = list(s)
    assert len(s) == len(ds) and sorted(order) == list(range(len(ds)))
    bounds = np.cumsum([0] + [m.num_frames for m in split.shards])
    runs = [order[i : i + 4] for i in range(0, len(order), 4)]
    for r in runs:
        k = np.searchsorted(bounds, r[0], side="right") - 1
        assert r == list(range(r[0], r[0] + len(r))) and (r[0] - bounds[k]) % 4 == 0 and r[-1] < bounds[k + 1]
    assert order != sorted(order)
    ds.epoch = 1
    assert list(s) != order  # drawn anew each epoch
    with pytest.raises(ValueError, match="positive"):
        ChunkRunSampler(ds, run=0)


def test_damaged_chunk_in_a_loader_worker_is_the_workers_one_line(fake_dataset, synth_template, tmp_path):
    """A DataLoader worker that hits a chunk failing its checksum: the loop ends with the
    worker's own ShardError line (torch folds the worker's traceback into the message)."""
    import shutil

    import h5py

    from mocagen.errors import ShardError
    from mocagen.train.data import worker_errors

    root = tmp_path / "ds"
    shutil.copytree(fake_dataset, root)
    path = root / "shards" / "train-00000.h5"
    with h5py.File(path, "r") as f:
        info = f["iuv"].id.get_chunk_info(0)
    with open(path, "r+b") as fh:
        fh.seek(info.byte_offset + info.size // 2)
        byte = fh.read(1)[0]
        fh.seek(info.byte_offset + info.size // 2)
        fh.write(bytes([byte ^ 0x5A]))
    ds = ShardDataset(open_dataset(root)["train"], synth_template, input_res=32, render_res=8, num_correspondences=4)
    loader = torch.utils.data.DataLoader(ds, batch_size=2, num_workers=1)
    with pytest.raises(ShardError) as err:
        list(worker_errors(loader))
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(f"{path}: dataset 'iuv' rows ") and "fletcher32" in msg
    assert "mocagen build" in msg


class _SignalMasks(torch.utils.data.Dataset):
    """Each item: the blocked-signal mask of the process that reads it (bit n-1 is signal n)."""

    def __len__(self) -> int:
        return 4

    def __getitem__(self, i: int) -> int:
        line = next(ln for ln in Path("/proc/self/status").read_text().splitlines() if ln.startswith("SigBlk:"))
        return int(line.split()[1], 16)


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="reads signal masks from /proc (Linux)")
def test_loader_workers_start_with_sigint_blocked():
    """Ctrl-C is the driver's alone: a loader worker never takes SIGINT, so none prints a
    traceback while it starts; the driver's own mask is as it was."""
    import signal

    from mocagen.train.data import worker_errors

    loader = torch.utils.data.DataLoader(_SignalMasks(), batch_size=1, num_workers=2)
    masks = [int(b) for batch in worker_errors(loader) for b in batch]
    assert len(masks) == 4
    assert all(m & (1 << (signal.SIGINT - 1)) for m in masks), [hex(m) for m in masks]
    assert signal.SIGINT not in signal.pthread_sigmask(signal.SIG_BLOCK, set())
