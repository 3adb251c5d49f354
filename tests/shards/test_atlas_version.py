"""Shards record the atlas version of their U, V; a dataset of atlas version 1 (no such
attribute) stays readable and says so; shards of two versions are refused in one line."""

from __future__ import annotations

import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

from mocagen.errors import ShardError
from mocagen.shards.reader import open_dataset

pytestmark = pytest.mark.gl


def test_build_records_the_template_atlas_version(smoke_build: Path, template) -> None:
    ds = open_dataset(smoke_build)
    assert template.atlas_version == 2 and ds.atlas_version == 2
    assert all(s.atlas_version == 2 for sp in ds.splits for s in ds[sp].shards)


def test_version_1_is_read_and_named_and_mixing_is_refused(smoke_build: Path, tmp_path: Path, rerecord_shards) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "copy"
    shutil.copytree(smoke_build, out)
    shards = sorted((out / "shards").glob("*.h5"))
    with h5py.File(shards[0], "r+") as f:  # as a build of atlas version 1 wrote it
        del f.attrs["atlas_version"]
    rerecord_shards(out)
    ds = open_dataset(out)
    split = ds[ds.splits[0]]
    assert split.atlas_version == 1 and split.atlas_versions == [1]
    assert split[0]["iuv"].shape[-1] == 3 and np.asarray(split[0]["iuv"])[..., 0].max() > 0
    with pytest.raises(ShardError, match=r"one atlas version .* found 1 \(.*test-00000.h5\), 2 \(.*train-00000.h5\)"):
        _ = ds.atlas_version
    for s in shards[1:]:
        with h5py.File(s, "r+") as f:
            del f.attrs["atlas_version"]
    rerecord_shards(out)
    assert open_dataset(out).atlas_version == 1
