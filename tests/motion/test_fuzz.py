"""Hypothesis fuzzing of the BVH reader: mutated valid text raises only MocagenError
subclasses, never anything else, and never hangs."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mocagen.errors import MocagenError
from mocagen.motion.bvh import parse_bvh

SMALL_BVH_TEXT = (Path(__file__).parent / "data" / "small.bvh").read_text()
TOKENS = ["{", "}", "JOINT", "End", "Site", "OFFSET", "CHANNELS", "ROOT", "MOTION", "Frames:",
          "Frame Time:", "nan", "1e999", "-0", "6", "7", "Xrotation", "\n", "\r\n", "\t", " ", "x", ""]  # fmt: skip


def _mutate(text: str, edits: list[tuple[int, int, str]]) -> str:
    for pos, length, insert in edits:
        p = pos % (len(text) + 1)
        text = text[:p] + insert + text[p + length % 8 :]
    return text


@settings(max_examples=300, deadline=2000, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.integers(0, 10_000), st.integers(0, 7),
                          st.one_of(st.sampled_from(TOKENS), st.text(max_size=4))), max_size=6))  # fmt: skip
def test_mutated_bvh_raises_only_mocagen_errors(edits):
    text = _mutate(SMALL_BVH_TEXT, edits)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpy RuntimeWarnings (overflow, invalid) count as failures
        try:
            clip = parse_bvh("fuzz.bvh", text.encode("utf-8", "surrogatepass"))
        except MocagenError:
            return
    assert np.isfinite(clip.rotations).all() and np.isfinite(clip.offsets).all()
    assert clip.rotations.shape[:2] == (clip.num_frames, clip.num_joints)


@settings(max_examples=150, deadline=2000)
@given(st.binary(max_size=400))
def test_random_bytes_raise_only_mocagen_errors(data):
    try:
        parse_bvh("fuzz.bvh", b"HIERARCHY\nROOT a\n{\n" + data)
    except MocagenError:
        pass
