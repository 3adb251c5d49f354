"""Edge cases of the transfer: axes, frame rates, one frame, broken numbers."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from synthetic import known_motion, make_source

from mocagen.errors import InputFileError
from mocagen.retarget.transfer import resample_source, transfer

Z_UP = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # ours (x, y, z) -> Z-up (x, -z, y)


@pytest.fixture(scope="module")
def source(body):  # type: ignore[no-untyped-def]
    rest = body.rest_joints(None)
    return make_source(rest, known_motion(np.random.default_rng(11), rest, frames=61))


def test_z_up_source_gives_the_same_clip(body, source) -> None:  # type: ignore[no-untyped-def]
    rot = source.rotations.copy()
    rot[:, 0] = Z_UP @ rot[:, 0]
    z_up = dataclasses.replace(source, rotations=rot, root_translation=source.root_translation @ Z_UP.T, up_axis="z")
    a, b = transfer(source, body).clip, transfer(z_up, body).clip
    assert np.abs(a.theta - b.theta).max() < 1e-4
    assert np.abs(a.root_translation - b.root_translation).max() < 1e-5


def test_resampling_keeps_fps_and_endpoints(body, source) -> None:  # type: ignore[no-untyped-def]
    fast = dataclasses.replace(source, fps=60.0)
    rot, root, _ = resample_source(fast, 30.0)
    assert rot.shape[0] == 31 and np.allclose(rot[0], source.rotations[0]) and np.allclose(rot[-1], source.rotations[-1])
    assert np.allclose(root[1], source.root_translation[2])
    slow = dataclasses.replace(source, fps=24.0)
    rot, _, _ = resample_source(slow, 30.0)
    assert rot.shape[0] == int(np.floor(60 * 30 / 24 + 1e-6)) + 1
    assert np.allclose(np.linalg.det(rot), 1.0) and np.allclose(rot @ np.swapaxes(rot, -1, -2), np.eye(3), atol=1e-9)
    clip = transfer(fast, body).clip
    assert clip.fps == 30.0 and clip.source_fps == 60.0 and clip.num_frames == 31


def test_single_frame(body, source) -> None:  # type: ignore[no-untyped-def]
    one = dataclasses.replace(source, rotations=source.rotations[:1], root_translation=source.root_translation[:1])
    clip = transfer(one, body).clip
    assert clip.num_frames == 1 and np.isfinite(clip.theta).all() and np.isfinite(clip.root_translation).all()


def test_nan_in_source_is_an_input_error(body, source) -> None:  # type: ignore[no-untyped-def]
    rot = source.rotations.copy()
    rot[5, 3] = np.nan
    with pytest.raises(InputFileError, match="NaN"):
        transfer(dataclasses.replace(source, rotations=rot, path="bad.bvh"), body)
