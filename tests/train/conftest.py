"""Fixtures of the trainer tests: a synthetic mirror-symmetric template and a tiny
shard dataset rendered from it (see train_fakes.py)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

try:
    import torch  # noqa: F401
except ImportError:  # the trainer is an optional extra: without torch, nothing here runs
    collect_ignore_glob = ["test_*.py"]

from train_fakes import synthetic_template  # noqa: E402


@pytest.fixture(scope="session")
def synth_template():
    return synthetic_template()


@pytest.fixture(scope="session")
def template_file(tmp_path_factory, synth_template):
    """The synthetic template saved as a template file (data.template of the fake runs)."""
    from mocagen.body.template import save_template

    path = tmp_path_factory.mktemp("tpl") / "synthetic.npz"
    save_template(synth_template, path)
    return path


@pytest.fixture(scope="session")
def fake_dataset(tmp_path_factory, synth_template):
    """64 px dataset: 6 train clips, 2 test clips of 8 frames, with face_id channel."""
    from train_fakes import write_fake_dataset

    root = tmp_path_factory.mktemp("fake_ds")
    return write_fake_dataset(root, synth_template, {"train": 6, "test": 2}, frames=8, size=64, clips_per_shard=3)
