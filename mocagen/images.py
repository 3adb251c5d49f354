"""Reading untrusted image files: what a header asks for is bounded before anything decodes.

A PNG or JPEG header of a few bytes can ask for gigapixels; OpenCV's own bound
(``CV_IO_MAX_IMAGE_PIXELS``, 2**30 pixels) still lets one file allocate 3 GiB. Every image
mocagen reads from a user (DensePose IUV and instance PNGs, a detection's ``uv_data``, the
photograph under an overlay, a texture atlas) goes through ``check_header_size`` first.
"""

from __future__ import annotations

import os
from typing import Any

from mocagen.errors import InputFileError

MAX_IMAGE_PIXELS = 100_000_000  # a header asking for more is refused before decoding (a 100 MP photograph)
HEADER_BYTES = 1 << 18  # how far into a JPEG its frame header is looked for (past EXIF and thumbnails)
_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
_JPEG_SOF = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}


def _jpeg_size(head: bytes) -> tuple[int, int] | None:
    """(W, H) from the first start-of-frame segment of a JPEG, None when not found in ``head``."""
    pos = 2
    while pos + 4 <= len(head):
        if head[pos] != 0xFF:
            return None
        marker = head[pos + 1]
        if marker == 0xFF:  # fill byte
            pos += 1
            continue
        if marker == 0x01 or 0xD0 <= marker <= 0xD8:  # no length field
            pos += 2
            continue
        length = int.from_bytes(head[pos + 2:pos + 4], "big")
        if marker in _JPEG_SOF:
            if pos + 9 > len(head):
                return None
            return int.from_bytes(head[pos + 7:pos + 9], "big"), int.from_bytes(head[pos + 5:pos + 7], "big")
        if marker == 0xDA or length < 2:  # scan data before any frame header: not a valid JPEG
            return None
        pos += 2 + length
    return None


def header_size(head: bytes) -> tuple[int, int] | None:
    """(W, H) that a PNG (its IHDR chunk) or JPEG (its frame header) header asks for, None
    when ``head`` is neither or too short to tell."""
    if len(head) >= 24 and head[:8] == _PNG_MAGIC and head[12:16] == b"IHDR":
        return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")
    if head[:2] == b"\xff\xd8":
        return _jpeg_size(head)
    return None


def check_header_size(head: bytes, path: str | os.PathLike[str], where: str | None = None) -> None:
    """InputFileError when an image header asks for more than MAX_IMAGE_PIXELS."""
    size = header_size(head)
    if size is not None and size[0] * size[1] > MAX_IMAGE_PIXELS:
        raise InputFileError(path, where, f"an image of at most {MAX_IMAGE_PIXELS:,} pixels",
                             f"a header of {size[0]} x {size[1]} px")  # fmt: skip


def read_image(path: str | os.PathLike[str], flags: int = -1, what: str = "a PNG image") -> Any:
    """The decoded image (``cv2.imread`` with ``flags``, default unchanged) of a file whose
    header passed ``check_header_size``; InputFileError naming the file otherwise."""
    import cv2

    try:
        with open(path, "rb") as fh:
            check_header_size(fh.read(HEADER_BYTES), path)
    except OSError as exc:
        raise InputFileError(path, None, "a readable image file", f"{type(exc).__name__}: {exc}") from None
    img = cv2.imread(str(path), flags)
    if img is None:
        raise InputFileError(path, None, what, "a file that does not decode as an image")
    return img
