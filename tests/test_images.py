"""mocagen.images: the size a PNG or JPEG header asks for, bounded before anything decodes,
in every reader of user images (DensePose files, the photograph, texture atlases)."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest

from mocagen.errors import InputFileError
from mocagen.images import (
    MAX_IMAGE_PIXELS,
    check_header_size,
    decode_image,
    header_size,
    read_image,
)

SHARED_PHOTO = Path(__file__).resolve().parents[2] / "shared" / "data" / "densepose" / "demo_im.jpg"


def png_header(w: int, h: int) -> bytes:
    """A PNG that is only a header asking for w x h RGB pixels (a decompression bomb's start)."""
    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    chunk = struct.pack(">I", len(ihdr)) + b"IHDR" + ihdr + struct.pack(">I", zlib.crc32(b"IHDR" + ihdr))
    return b"\x89PNG\r\n\x1a\n" + chunk + struct.pack(">I", 0) + b"IEND" + struct.pack(">I", zlib.crc32(b"IEND"))


def jpeg_header(w: int, h: int, app_bytes: int = 16) -> bytes:
    """SOI, one APP1 segment of ``app_bytes`` payload (EXIF's place), then a baseline SOF0 asking for w x h."""
    app = b"\xff\xe1" + struct.pack(">H", app_bytes + 2) + b"\0" * app_bytes
    sof = b"\xff\xc0" + struct.pack(">HBHHB", 17, 8, h, w, 3) + b"\x01\x22\x00\x02\x11\x01\x03\x11\x01"
    return b"\xff\xd8" + app + sof + b"\xff\xd9"


@pytest.mark.parametrize(("ext", "fmt"), [(".png", "png"), (".jpg", "jpeg")])
def test_header_size_of_real_files(tmp_path, ext, fmt):
    img = np.random.default_rng(0).integers(0, 255, (37, 53, 3), dtype=np.uint8)
    cv2.imwrite(str(tmp_path / f"a{ext}"), img)
    assert header_size((tmp_path / f"a{ext}").read_bytes()) == (fmt, (53, 37))
    assert read_image(tmp_path / f"a{ext}").shape == (37, 53, 3)
    ok, prog = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_PROGRESSIVE, 1])
    assert ok and header_size(prog.tobytes()) == ("jpeg", (53, 37))  # SOF2


@pytest.mark.skipif(not SHARED_PHOTO.is_file(), reason="../shared/data/densepose/demo_im.jpg not present")
def test_header_size_of_densepose_demo_photograph():
    img = read_image(SHARED_PHOTO)
    assert header_size(SHARED_PHOTO.read_bytes()) == ("jpeg", (img.shape[1], img.shape[0])) == ("jpeg", (1116, 600))


def test_headers_asking_for_more_than_the_bound_are_refused(tmp_path):
    assert header_size(png_header(200_000, 150_000)) == ("png", (200_000, 150_000))
    assert header_size(jpeg_header(20_000, 10_000)) == ("jpeg", (20_000, 10_000))
    for app in (60_000, 65_000):  # EXIF-sized blocks ...
        assert header_size(jpeg_header(20_000, 10_000, app_bytes=app)) == ("jpeg", (20_000, 10_000))
    many = b"\xff\xd8" + (b"\xff\xe2" + (65_533).to_bytes(2, "big") + b"\0" * 65_531) * 6  # ... 384 KiB of them
    assert header_size(many + jpeg_header(30_000, 30_000)[2:]) == ("jpeg", (30_000, 30_000))
    junk = jpeg_header(20_000, 10_000)
    assert header_size(junk[:2] + b"\x00\x17" + junk[2:]) == ("jpeg", (20_000, 10_000))  # stray bytes, skipped as libjpeg does
    check_header_size(jpeg_header(10_000, 10_000), "x.jpg")  # exactly the bound: allowed
    assert 10_000 * 10_000 == MAX_IMAGE_PIXELS
    for name, data, found in (("a.png", png_header(200_000, 150_000), "200000 x 150000"),
                              ("b.jpg", jpeg_header(20_000, 10_000, 60_000), "20000 x 10000"),
                              ("c.jpg", many + jpeg_header(30_000, 30_000)[2:], "30000 x 30000")):  # fmt: skip
        (tmp_path / name).write_bytes(data)
        with pytest.raises(InputFileError, match=rf"{name}: expected an image of at most 100,000,000 pixels, found a header of {found} px"):
            read_image(tmp_path / name)


def test_other_formats_and_headers_without_a_size_are_refused(tmp_path):
    img = np.zeros((30, 20, 3), np.uint8)
    for ext in (".bmp", ".ppm", ".tiff"):
        ok, data = cv2.imencode(ext, img)
        (tmp_path / f"x{ext}.png").write_bytes(data.tobytes())  # decodable by OpenCV, named .png
        with pytest.raises(InputFileError, match=rf"x\{ext}\.png: expected a PNG image, found data that is neither a PNG nor a JPEG"):
            read_image(tmp_path / f"x{ext}.png")
    sos_first = b"\xff\xd8\xff\xda\x00\x08" + b"\0" * 100
    assert header_size(sos_first) == ("jpeg", None) and header_size(png_header(5, 5)[:20]) == ("png", None)
    (tmp_path / "cut.jpg").write_bytes(sos_first)
    with pytest.raises(InputFileError, match="cut.jpg: expected a photo, found a JPEG without a readable size in its header"):
        read_image(tmp_path / "cut.jpg", what="a photo")


def test_unreadable_and_missing_files_name_the_file(tmp_path):
    (tmp_path / "junk.png").write_bytes(b"not an image")
    with pytest.raises(InputFileError, match="junk.png: expected a PNG image, found data that is neither a PNG nor a JPEG"):
        read_image(tmp_path / "junk.png")
    with pytest.raises(InputFileError, match="gone.png: expected a readable image file, found FileNotFoundError"):
        read_image(tmp_path / "gone.png")


def test_every_reader_of_user_images_checks_the_header(tmp_path):
    from mocagen.qa.chart_stats import measure_densepose
    from mocagen.qa.texture import load_texture_atlas

    (tmp_path / "atlas.jpg").write_bytes(jpeg_header(20_000, 30_000))
    with pytest.raises(InputFileError, match="atlas.jpg: expected an image of at most 100,000,000 pixels"):
        load_texture_atlas(tmp_path / "atlas.jpg")
    (tmp_path / "demo_im_IUV.png").write_bytes(png_header(200_000, 150_000))
    with pytest.raises(InputFileError, match="demo_im_IUV.png: expected an image of at most 100,000,000 pixels"):
        measure_densepose(tmp_path)


def test_no_reader_decodes_a_user_image_without_the_check():
    root = Path(__file__).resolve().parents[1] / "mocagen"
    calls = sorted(f"{p.relative_to(root)}:{call}" for p in root.rglob("*.py") for call in ("imread", "imdecode")
                   if f"cv2.{call}(" in p.read_text())  # fmt: skip
    assert calls == ["images.py:imdecode", "images.py:imread"], calls


def test_a_damaged_png_is_one_error_quoting_the_codec_and_nothing_else_on_stderr(tmp_path, capfd):
    img = np.random.default_rng(1).integers(0, 255, (64, 80, 3), dtype=np.uint8)
    ok, png = cv2.imencode(".png", img)
    data = png.tobytes()
    (tmp_path / "cut.png").write_bytes(data[: len(data) // 2])
    with pytest.raises(InputFileError, match=r"cut.png: expected a PNG image, found \d+ bytes that do not decode as "
                                             r"an image"):  # fmt: skip
        read_image(tmp_path / "cut.png")
    flipped = bytearray(data)
    flipped[200:260] = bytes(b ^ 0x55 for b in flipped[200:260])  # inside IDAT: filter bytes and CRC broken
    with pytest.raises(InputFileError, match=r"det.json:\[0\].uv_data: expected a PNG image, found \d+ bytes that do "
                                             r"not decode as an image \(libpng error: IDAT: CRC error\)"):  # fmt: skip
        decode_image(bytes(flipped), "det.json", "[0].uv_data")
    assert capfd.readouterr().err == ""


def test_a_jpeg_cut_short_decodes_as_far_as_it_goes_with_one_warning(tmp_path, capfd, caplog):
    yy, xx = np.mgrid[:96, :128]
    img = np.dstack([xx * 2, yy * 2, (xx + yy)]).astype(np.uint8)
    ok, jpg = cv2.imencode(".jpg", img)
    data = jpg.tobytes()
    (tmp_path / "cut.jpg").write_bytes(data[: len(data) // 2])
    with caplog.at_level("WARNING", logger="mocagen.images"):
        out = read_image(tmp_path / "cut.jpg", cv2.IMREAD_COLOR)
    assert out.shape == (96, 128, 3)
    assert np.abs(out[:20].astype(int) - img[:20]).mean() < 4  # the rows before the cut decode
    assert [r.getMessage() for r in caplog.records] == [f"warning: {tmp_path / 'cut.jpg'}: Premature end of JPEG file"]
    assert capfd.readouterr().err == ""
