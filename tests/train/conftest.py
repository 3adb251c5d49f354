"""Fixtures of the trainer tests: a synthetic mirror-symmetric template and a tiny
shard dataset rendered from it (see train_fakes.py)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

pytest.importorskip("torch")
sys.path.insert(0, str(Path(__file__).parent))

from train_fakes import synthetic_template  # noqa: E402


@pytest.fixture(scope="session")
def synth_template():
    return synthetic_template()
