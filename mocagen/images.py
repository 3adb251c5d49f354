"""Reading untrusted image files: what a header asks for is bounded before anything decodes.

A PNG or JPEG header of a few bytes can ask for gigapixels; OpenCV's own bound
(``CV_IO_MAX_IMAGE_PIXELS``, 2**30 pixels) still lets one file allocate 3 GiB. Every image
mocagen reads from a user (DensePose IUV and instance PNGs, a detection's ``uv_data``, the
photograph under an overlay, a texture atlas) is a PNG or a JPEG whose size is read from its
header first (``check_header_size``); any other data is refused, since OpenCV would decode
formats whose size is not checked here.

libpng and libjpeg print their messages on the process's stderr, below Python; while OpenCV
decodes, file descriptor 2 is captured (``_codec_messages``), so that a file that does not
decode is one error line that quotes the codec, and one that decodes with a complaint (a JPEG
cut short decodes as far as it goes: "Premature end of JPEG file") one warning naming the file.
"""

from __future__ import annotations

import io
import logging
import os
import sys
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import IO, Any

from mocagen.errors import InputFileError

log = logging.getLogger(__name__)

MAX_IMAGE_PIXELS = 100_000_000  # a header asking for more is refused before decoding (a 100 MP photograph)
_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
_JPEG_SOF = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}
_CHUNK = 1 << 16


def _next_ff(fh: IO[bytes]) -> bool:
    """Move ``fh`` just past the next 0xFF byte; False at the end. Bytes between segments are
    skipped, as libjpeg skips them (with a warning), so the walk sees the segments it decodes."""
    while True:
        chunk = fh.read(_CHUNK)
        if not chunk:
            return False
        k = chunk.find(b"\xff")
        if k >= 0:
            fh.seek(k + 1 - len(chunk), os.SEEK_CUR)
            return True


def _jpeg_size(fh: IO[bytes]) -> tuple[int, int] | None:
    """(W, H) of the first start-of-frame segment of the JPEG ``fh`` (positioned after its SOI
    marker), walking the segments by their lengths; None when there is none before the scan."""
    while _next_ff(fh):
        marker = fh.read(1)
        while marker == b"\xff":  # fill bytes
            marker = fh.read(1)
        if not marker:
            return None
        m = marker[0]
        if m in (0x00, 0x01) or 0xD0 <= m <= 0xD8:  # no length field
            continue
        if m in (0xD9, 0xDA):  # end of image, or scan data before any frame header
            return None
        head = fh.read(7 if m in _JPEG_SOF else 2)
        if len(head) < 2 or (m in _JPEG_SOF and len(head) < 7):
            return None
        if m in _JPEG_SOF:
            return int.from_bytes(head[5:7], "big"), int.from_bytes(head[3:5], "big")
        length = int.from_bytes(head[:2], "big")
        if length < 2:
            return None
        fh.seek(length - 2, os.SEEK_CUR)
    return None


def header_size(data: bytes | IO[bytes]) -> tuple[str, tuple[int, int] | None] | None:
    """The format and (W, H) that a PNG (its IHDR chunk) or JPEG (its frame header) asks for:
    ``("png", (W, H))``, ``("jpeg", (W, H))``, ``(format, None)`` when the header is cut short
    or the JPEG has no frame header, None when ``data`` (bytes or a binary file at its start)
    is neither format."""
    fh = io.BytesIO(data) if isinstance(data, bytes) else data
    head = fh.read(24)
    if head[:8] == _PNG_MAGIC:
        if len(head) < 24 or head[12:16] != b"IHDR":
            return "png", None
        return "png", (int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big"))
    if head[:2] == b"\xff\xd8":
        fh.seek(2 - len(head), os.SEEK_CUR)
        return "jpeg", _jpeg_size(fh)
    return None


def check_header_size(data: bytes | IO[bytes], path: str | os.PathLike[str], where: str | None = None,
                      what: str = "a PNG or JPEG image") -> None:  # fmt: skip
    """InputFileError unless ``data`` is a PNG or JPEG whose header asks for at most
    MAX_IMAGE_PIXELS."""
    found = header_size(data)
    if found is None:
        raise InputFileError(path, where, what, "data that is neither a PNG nor a JPEG")
    fmt, size = found
    if size is None:
        raise InputFileError(path, where, what, f"a {fmt.upper()} without a readable size in its header")
    if size[0] * size[1] > MAX_IMAGE_PIXELS:
        raise InputFileError(path, where, f"an image of at most {MAX_IMAGE_PIXELS:,} pixels",
                             f"a header of {size[0]} x {size[1]} px")  # fmt: skip


@contextmanager
def _codec_messages() -> Iterator[list[str]]:
    """The lines written to file descriptor 2 inside the block (by C libraries: libpng,
    libjpeg), collected into the yielded list at its end instead of reaching stderr. Lines that
    other threads write meanwhile are collected too; decoding one image is short."""
    found: list[str] = []
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):  # no usable fd 2: nothing to capture
        yield found
        return
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield found
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            found += [ln.strip() for ln in tmp.read(1 << 16).decode("utf-8", "replace").splitlines() if ln.strip()]


def _decoded(decode: Callable[[], Any], path: str | os.PathLike[str], where: str | None, what: str, size: int) -> Any:
    with _codec_messages() as messages:
        img = decode()
    if img is None:
        said = f" ({'; '.join(messages[-2:])})" if messages else ""
        raise InputFileError(path, where, what, f"{size} bytes that do not decode as an image{said}")
    if messages:
        name = f"{path}:{where}" if where else str(path)
        log.warning("warning: %s: %s", name, "; ".join(messages[-2:]))
    return img


def decode_image(data: bytes, path: str | os.PathLike[str], where: str | None = None, flags: int = -1,
                 what: str = "a PNG image") -> Any:  # fmt: skip
    """The decoded image of PNG or JPEG bytes whose header passed ``check_header_size``:
    ``cv2.imdecode(data, flags)`` (default unchanged: (H, W) or (H, W, C) uint8/uint16, BGR
    order). InputFileError naming ``path`` (and ``where`` inside it) when the data does not
    decode, quoting the codec's message; the codec's complaints about data it did decode
    are logged as one warning."""
    import cv2
    import numpy as np

    check_header_size(data, path, where, what)
    return _decoded(lambda: cv2.imdecode(np.frombuffer(data, np.uint8), flags), path, where, what, len(data))


def read_image(path: str | os.PathLike[str], flags: int = -1, what: str = "a PNG image") -> Any:
    """``cv2.imread(path, flags)`` of a PNG or JPEG file whose header passed
    ``check_header_size``, with the codec's messages as in ``decode_image`` (a JPEG cut short
    decodes as far as it goes, with a warning); InputFileError naming the file otherwise."""
    import cv2

    try:
        with open(path, "rb") as fh:
            check_header_size(fh, path, what=what)
        size = os.path.getsize(path)
    except OSError as exc:
        raise InputFileError(path, None, "a readable image file", f"{type(exc).__name__}: {exc}") from None
    # imread, not imdecode of the bytes: OpenCV's imdecode refuses a JPEG cut short that imread decodes
    return _decoded(lambda: cv2.imread(str(path), flags), path, None, what, size)
