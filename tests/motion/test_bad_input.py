"""Bad input: every malformed file gives an InputFileError naming file, place,
expected and found."""

from __future__ import annotations

import numpy as np
import pytest

from mocagen.errors import InputFileError, RecipeError
from mocagen.motion import load_motion
from mocagen.motion.bvh import parse_bvh

PNG = b"\x89PNG\r\n\x1a\n" + bytes(200)


def _err(text: str | bytes, name: str = "bad.bvh") -> str:
    raw = text.encode() if isinstance(text, str) else text
    with pytest.raises(InputFileError) as info:
        parse_bvh(name, raw)
    return str(info.value)


def test_wrong_channel_count(small_bvh):
    msg = _err(small_bvh.replace("1 91 2  0 0 0", "1 91 2  0 0"))
    assert msg == "bad.bvh:34: expected 18 values (one per channel), found 17 values"


def test_truncated_mid_row(small_bvh):
    msg = _err(small_bvh[: small_bvh.rindex("5 -6 7")])
    assert msg.startswith("bad.bvh:35: expected 18 values") and "found 15 values" in msg


def test_truncated_in_hierarchy(small_bvh):
    msg = _err(small_bvh[: small_bvh.index("JOINT Leg")])
    assert msg.startswith("bad.bvh:") and "found end of HIERARCHY (file truncated?)" in msg


def test_non_numeric_value(small_bvh):
    msg = _err(small_bvh.replace("0 22 0 0 90 0", "0 22 0 abc 90 0"))
    assert msg == "bad.bvh:34: expected a number (value 13), found 'abc'"


@pytest.mark.parametrize("bad", ["nan", "inf", "-1e999"])
def test_non_finite_value(small_bvh, bad):
    msg = _err(small_bvh.replace("1 92 2", f"1 {bad} 2"))
    assert msg == f"bad.bvh:35: expected finite numbers (value 2), found '{bad}'"


def test_non_numeric_offset(small_bvh):
    msg = _err(small_bvh.replace("OFFSET 5 -40 0", "OFFSET 5 x 0"))
    assert msg == "bad.bvh:22: expected an OFFSET value, found 'x'"


def test_bad_channel_name_and_count(small_bvh):
    assert _err(small_bvh.replace("3 Yrotation Zrotation", "3 Yrotation Wrotation")).startswith(
        "bad.bvh:23: expected a channel name like 'Xposition' or 'Zrotation', found 'Wrotation'")  # fmt: skip
    assert "found '99'" in _err(small_bvh.replace("CHANNELS 3 Yrotation", "CHANNELS 99 Yrotation"))


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        ("Frames: 3", "Frames: three", "bad.bvh:31: expected 'Frames: N' with N a whole number, found 'three'"),
        ("Frame Time: .0333333", "Frame Time: 0", "bad.bvh:32: expected 'Frame Time: SECONDS' > 0, found '0'"),
        ("Frame Time: .0333333", "Fps: 30", "bad.bvh:32: expected a 'Frame Time: ...' line, found 'Fps: 30'"),
        ("MOTION", "MOTIONS", "bad.bvh:30: expected 'MOTION' after the ROOT's closing '}', found 'MOTIONS'"),
        ("HIERARCHY", "HIERARCHIE", "bad.bvh:1: expected 'HIERARCHY', found 'HIERARCHIE'"),
    ],
)
def test_bad_motion_header(small_bvh, old, new, expected):
    assert expected in _err(small_bvh.replace(old, new))


def test_huge_declared_frame_count_is_bounded(small_bvh):
    msg = _err(small_bvh.replace("Frames: 3", "Frames: 99999999999999999999"))
    assert "expected 99999999999999999999 frame rows" in msg and "found 3 complete rows" in msg


def test_empty_and_binary_bvh():
    assert _err(b"") == "bad.bvh: expected a BVH file starting with 'HIERARCHY', found an empty file (0 bytes)"
    assert "binary data" in _err(PNG)


def test_no_rows(small_bvh):
    text = small_bvh[: small_bvh.index("1 90 2")].replace("Frames: 3", "Frames: 0")
    assert "no data rows" in _err(text)


def test_png_renamed_fbx_and_empty_fbx(tmp_path):
    png = tmp_path / "walk.fbx"
    png.write_bytes(PNG)
    with pytest.raises(InputFileError) as info:
        load_motion(png)
    assert str(info.value) == f"{png}:byte 0: expected an FBX file ('Kaydara FBX Binary' header or ASCII FBX), found PNG image data"
    empty = tmp_path / "empty.fbx"
    empty.write_bytes(b"")
    with pytest.raises(InputFileError, match="empty.fbx: expected an FBX file, found an empty file"):
        load_motion(empty)


def test_truncated_fbx(shared_motion, tmp_path):
    raw = (shared_motion / "fbx/mixamo_noskin/Running.fbx").read_bytes()
    cut = tmp_path / "cut.fbx"
    cut.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(InputFileError) as info:
        load_motion(cut)
    msg = str(info.value)
    assert msg.startswith(f"{cut}: expected an FBX file ufbx can read, found ufbx ")


def test_unknown_suffix_lists_choices(tmp_path):
    p = tmp_path / "walk.c3d"
    p.write_bytes(b"x")
    with pytest.raises(InputFileError, match=r"expected a motion file with suffix \.bvh, \.fbx, found suffix '\.c3d'"):
        load_motion(p)


def test_missing_file(tmp_path):
    with pytest.raises(InputFileError, match="no such file"):
        load_motion(tmp_path / "nope.bvh")


@pytest.mark.parametrize("scale", [0, -1, float("nan"), "cm"])
def test_bad_unit_scale(small_bvh, scale):
    with pytest.raises(RecipeError, match="unit_scale: expected metres per file unit"):
        parse_bvh("a.bvh", small_bvh.encode(), unit_scale=scale)


def test_uppercase_suffix(tmp_path, small_bvh):
    p = tmp_path / "A.BVH"
    p.write_text(small_bvh)
    assert load_motion(p).num_frames == 3
    assert np.isfinite(load_motion(p).offsets).all()


def test_long_clip_is_refused_before_resampling(small_bvh):
    # 3 rows and 'Frame Time: 100000' (a 5 KB file) would resample to 6,000,001 frames (4.5 GiB)
    msg = _err(small_bvh.replace("Frame Time: .0333333", "Frame Time: 100000"))
    assert msg == ("bad.bvh:32: expected a clip of at most 600 s (18000 frames at 30 fps), found 3 frames at "
                   "1e-05 fps = 200000 s (6000001 frames at 30 fps)")
    ok = parse_bvh("ok.bvh", small_bvh.replace("Frame Time: .0333333", "Frame Time: 300").encode())  # exactly 600 s
    assert ok.num_frames == 3 and ok.fps == pytest.approx(1 / 300)


def test_resampling_is_bounded_for_every_reader(small_bvh):
    from mocagen.retarget.transfer import resample_source

    clip = parse_bvh("slow.fbx", small_bvh.encode())
    clip.fps = 0.001  # as an FBX or any other reader could declare
    with pytest.raises(InputFileError) as info:
        resample_source(clip)
    assert str(info.value) == ("slow.fbx: expected a clip of at most 600 s (18000 frames at 30 fps), found 3 frames "
                               "at 0.001 fps = 2000 s (60001 frames at 30 fps)")
    clip.fps = 1 / 300
    rot, root, _ = resample_source(clip)
    assert rot.shape[0] == root.shape[0] == 18001


@pytest.mark.parametrize("big", ["1e308", "-2e7"])
def test_value_beyond_float_safe_range_names_line_and_frame(small_bvh, big):
    """A finite value so large that lengths in metres overflow later (1e308 cm) is refused by the reader."""
    msg = _err(small_bvh.replace("1 92 2", f"1 {big} 2"))
    assert msg == f"bad.bvh:35: expected numbers within ±1e+07 (frame 3, value 2), found '{big}'"
    msg = _err(small_bvh.replace("OFFSET 5 -40 0", f"OFFSET 5 {big} 0"))
    assert msg.startswith("bad.bvh:") and msg.endswith(f": expected an OFFSET value within ±1e+07, found '{big}'")
    assert parse_bvh("ok.bvh", small_bvh.replace("1 92 2", "1 9999999 2").encode()).num_frames == 3
