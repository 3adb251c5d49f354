"""Helpers for the motion reader tests."""

from __future__ import annotations

from pathlib import Path

import pytest

SMALL_BVH_PATH = Path(__file__).parent / "data" / "small.bvh"


@pytest.fixture
def small_bvh() -> str:
    """data/small.bvh: 4 joints -- 6-channel root (ZXY), 3-channel Spine (ZYX),
    6-channel Head (XYZ) with an End Site, 3-channel Leg (YZX) with an End Site;
    cm-sized (joint height 0.85 m plus end sites at 0.01 m/unit); 3 frames, 30 fps.
    'Frames:' is on line 31, data rows on lines 33-35."""
    return SMALL_BVH_PATH.read_text()


@pytest.fixture(scope="session")
def fbx_clip(shared_motion):
    """fbx_clip(name) -> SourceClip of shared_motion/name, read once per test run, with
    ufbx's evaluate_scene world matrices of every 4th frame and the last one in
    meta["ufbx_world"]."""
    from mocagen.motion.fbx import load_fbx

    cache: dict[str, object] = {}

    def get(name: str):
        if name not in cache:
            cache[name] = load_fbx(shared_motion / name, oracle_frames="0::4,-1")
        return cache[name]

    return get
