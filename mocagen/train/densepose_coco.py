"""The COCO DensePose results JSON for ``mocagen predict`` (docs/predict.md, "Inputs").

A list of detections ``{image_id, bbox [x, y, w, h], score, uv_shape [3, h, w], uv_data}``,
``uv_data`` a base64 PNG of the box's (I, U, V) written as RGB, so ``cv2.imdecode`` returns
(V, U, I): the channels are reversed here. Every field is checked before it is used (one line
naming the file, the detection and the key); an ``image_id`` becomes a file-name-safe NAME
(``image_name``), and two ids of one NAME are refused. Each detection becomes a
:class:`mocagen.train.densepose_io.Person` holding a whole-image IUV; two detections of one
person are joined (``coco_duplicates``).
"""

from __future__ import annotations

import base64
import binascii
import json
import math
import os
import re
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from mocagen.errors import InputFileError
from mocagen.files import json_loads
from mocagen.images import decode_image
from mocagen.train.densepose_io import (
    MAX_MERGE_INSTANCES,
    MAX_PEOPLE_BYTES,
    Person,
    check_iuv,
    check_people_bytes,
    new_person,
)

MAX_IMAGE_SIDE = 65535  # px: a box reaching farther is no photograph's
DUPLICATE_SHARE = 0.8  # of a detection's pixels that a larger detection also claims ...
DUPLICATE_AGREE = 0.5  # ... with the same part on at least this share of them: one person twice


def _field(det: Any, key: str, path: Path, where: str) -> Any:
    if not isinstance(det, dict) or key not in det:
        raise InputFileError(path, where, f"a detection object with '{key}'", type(det).__name__ if not isinstance(det, dict)
                             else f"keys {sorted(det)}")  # fmt: skip
    return det[key]


def _number(value: Any) -> bool:
    """A JSON number that is finite (``json`` reads NaN and Infinity; a bool is not a number)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def decode_uv_data(det: Any, path: Path, where: str) -> np.ndarray:
    """A detection's ``uv_data`` -> (h, w, 3) uint8 (I, U * 255, V * 255) (PNG RGB order reversed),
    checked against its ``uv_shape`` [3, h, w]."""
    text = _field(det, "uv_data", path, where)
    if not isinstance(text, str):
        raise InputFileError(path, f"{where}.uv_data", "base64 text of a PNG", type(text).__name__)
    try:
        raw = base64.b64decode(text, validate=True)
    except (binascii.Error, ValueError):
        raise InputFileError(path, f"{where}.uv_data", "base64 text of a PNG", "text that is not base64") from None
    img = decode_image(raw, path, f"{where}.uv_data", cv2.IMREAD_UNCHANGED, "a base64 PNG")
    if img.ndim != 3 or img.shape[2] != 3:
        raise InputFileError(path, f"{where}.uv_data", "an RGB PNG of (I, U, V)", f"an image of shape {img.shape}")
    iuv = np.ascontiguousarray(img[..., ::-1])
    shape = _field(det, "uv_shape", path, where)
    if not (isinstance(shape, list) and len(shape) == 3 and all(isinstance(v, int) and not isinstance(v, bool) for v in shape)
            and shape[0] == 3):  # fmt: skip
        raise InputFileError(path, f"{where}.uv_shape", "[3, h, w] ints", _shown(shape))
    if shape[1:] != list(iuv.shape[:2]):
        raise InputFileError(path, f"{where}.uv_shape", f"[3, {iuv.shape[0]}, {iuv.shape[1]}] (the decoded uv_data)",
                             shape)  # fmt: skip
    return check_iuv(iuv, path, f"{where}.uv_data")


def _shown(value: Any) -> str:
    text = json.dumps(value) if isinstance(value, (list, dict)) else repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _bbox(det: Any, path: Path, where: str) -> tuple[int, int, float, float]:
    """(x, y) integer top-left and (w, h) of a detection's ``bbox`` [x, y, w, h]: finite, x, y >= 0, w, h > 0."""
    box = _field(det, "bbox", path, where)
    if not (isinstance(box, list) and len(box) == 4 and all(_number(v) for v in box)):
        raise InputFileError(path, f"{where}.bbox", "[x, y, w, h] finite numbers", _shown(box))
    if box[0] < 0 or box[1] < 0:
        raise InputFileError(path, f"{where}.bbox", "x, y >= 0", box[:2])
    if box[2] <= 0 or box[3] <= 0:
        raise InputFileError(path, f"{where}.bbox", "w, h > 0", box[2:])
    if max(box[0] + box[2], box[1] + box[3]) > MAX_IMAGE_SIDE:
        raise InputFileError(path, f"{where}.bbox", f"a box inside an image of at most {MAX_IMAGE_SIDE} px a side "
                             "(JPEG's largest)", f"x + w = {box[0] + box[2]:g}, y + h = {box[1] + box[3]:g}")  # fmt: skip
    return int(box[0]), int(box[1]), float(box[2]), float(box[3])


def _score(det: Any, path: Path, where: str) -> float:
    score = _field(det, "score", path, where)
    if not (_number(score) and 0.0 <= score <= 1.0):
        raise InputFileError(path, f"{where}.score", "a number in [0, 1]", _shown(score))
    return float(score)


_UNSAFE_NAME = re.compile(r"[^A-Za-z0-9_-]+")
MAX_ID_CHARS = 64  # of an image id in an output file name


def _image_id(det: Any, path: Path, where: str) -> str | int:
    """A detection's ``image_id`` (0 when absent): a str or an int."""
    image_id = det.get("image_id", 0)
    if isinstance(image_id, bool) or not isinstance(image_id, (str, int)):
        raise InputFileError(path, f"{where}.image_id", "a string or an int", _shown(image_id))
    return image_id


def image_name(stem: str, image_id: str | int) -> str:
    """The NAME of an image of a results JSON ``stem`` with several images: ``stem-ID``, ID
    with every run of characters other than letters, digits, ``_`` and ``-`` (path
    separators, dots) as one ``_``, at most MAX_ID_CHARS of it."""
    safe = _UNSAFE_NAME.sub("_", str(image_id))[:MAX_ID_CHARS]
    return f"{stem}-{safe}"


def _image_names(images: list[str | int], path: Path) -> dict[str | int, str]:
    """Each image id's NAME (the file stem alone for one image, else ``image_name``),
    InputFileError when two ids give one NAME."""
    names: dict[str | int, str] = {}
    owner: dict[str, str | int] = {}
    for image_id in images:
        name = path.stem if len(images) == 1 else image_name(path.stem, image_id)
        if owner.setdefault(name, image_id) != image_id:
            raise InputFileError(path, "image_id", f"image ids with distinct output names ({name}-K)",
                                 f"{owner[name]!r} and {image_id!r}")  # fmt: skip
        names[image_id] = name
    return names


def coco_duplicates(patches: list[tuple[int, int, np.ndarray]], scores: list[float]) -> list[list[int]]:
    """Groups of detections of one image that estimate one person: ``patches`` (x, y, IUV of the
    box). A detection whose pixels lie for DUPLICATE_SHARE inside a larger detection's (or an
    as large one's of higher score), with the same part on DUPLICATE_AGREE of them (a partial
    box inside a whole one, which box NMS keeps; the same person twice), joins the largest
    such; each group lists the kept detection first."""
    size = [int((iuv[..., 0] > 0).sum()) for _, _, iuv in patches]
    rank = [(size[k], scores[k], -k) for k in range(len(patches))]
    groups = {k: [k] for k in range(len(patches))}
    if len(patches) > MAX_MERGE_INSTANCES:
        return list(groups.values())
    for a in sorted(range(len(patches)), key=rank.__getitem__):
        if size[a] == 0:
            continue
        xa, ya, ia = patches[a]
        best = None
        for b in groups:
            xb, yb, ib = patches[b]
            if b == a or rank[b] < rank[a]:
                continue
            x0, y0 = max(xa, xb), max(ya, yb)
            x1, y1 = min(xa + ia.shape[1], xb + ib.shape[1]), min(ya + ia.shape[0], yb + ib.shape[0])
            if x1 <= x0 or y1 <= y0:
                continue
            pa, pb = ia[y0 - ya : y1 - ya, x0 - xa : x1 - xa, 0], ib[y0 - yb : y1 - yb, x0 - xb : x1 - xb, 0]
            shared = (pa > 0) & (pb > 0)
            n = int(shared.sum())
            if n >= DUPLICATE_SHARE * size[a] and (pa == pb)[shared].mean() >= DUPLICATE_AGREE and (best is None or rank[b] > rank[best]):
                best = b
        if best is not None:
            groups[best] += groups.pop(a)
    return list(groups.values())


def read_coco_people(path: str | os.PathLike[str], image_size: tuple[int, int] | None = None,
                     merge: bool = True) -> list[Person]:  # fmt: skip
    """People of a COCO DensePose results JSON, one per detection, each pasted at its box into
    an image of ``image_size`` (W, H) (default: the smallest that holds every box of its image);
    unless ``merge`` is False, a detection that repeats part of a larger one is left out
    (``coco_duplicates``). ``instances``: the detections' positions in the list."""
    p = Path(path)
    try:
        dets = json_loads(p.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputFileError(p, None, "a COCO DensePose results JSON", f"unreadable JSON ({exc})") from None
    if not isinstance(dets, list):
        raise InputFileError(p, None, "a JSON list of detections", type(dets).__name__)
    decoded = []
    held = 0
    for k, det in enumerate(dets):
        where = f"[{k}]"
        iuv = decode_uv_data(det, p, where)
        held += iuv.nbytes
        if held > MAX_PEOPLE_BYTES:
            raise InputFileError(p, where, f"detections of at most {MAX_PEOPLE_BYTES >> 30} GiB of decoded IUV in all",
                                 f"{held >> 20} MiB by this one")  # fmt: skip
        x, y, w, h = _bbox(det, p, where)
        if abs(iuv.shape[1] - w) > 1 or abs(iuv.shape[0] - h) > 1:  # a box of float size, rounded either way
            raise InputFileError(p, f"{where}.uv_shape", f"[3, h, w] of the bbox's {h:g} x {w:g} px (within 1 px)",
                                 [3, *iuv.shape[:2]])  # fmt: skip
        score = _score(det, p, where)
        if image_size is not None and (x >= image_size[0] or y >= image_size[1]):
            raise InputFileError(p, f"{where}.bbox", f"a box starting inside the {image_size[0]} x {image_size[1]} px image",
                                 [x, y])  # fmt: skip
        decoded.append((_image_id(det, p, where), x, y, iuv, score, k))
    images = list(dict.fromkeys(d[0] for d in decoded))
    names = _image_names(images, p)
    people: list[Person] = []
    for image_id in images:
        mine = [d for d in decoded if d[0] == image_id]
        W = max(x + iuv.shape[1] for _, x, _, iuv, _, _ in mine) if image_size is None else image_size[0]
        H = max(y + iuv.shape[0] for _, _, y, iuv, _, _ in mine) if image_size is None else image_size[1]
        name = names[image_id]
        groups = [[k] for k in range(len(mine))]
        if merge:
            groups = coco_duplicates([(x, y, iuv) for _, x, y, iuv, _, _ in mine], [d[4] for d in mine])
        check_people_bytes(len(people) + len(groups), (H, W), p)
        for k, g in enumerate(sorted(groups)):
            _, x, y, iuv, _, _ = mine[g[0]]
            score = max(mine[i][4] for i in g)  # the detector's confidence that this person is there
            full = np.zeros((H, W, 3), np.uint8)
            h, w = min(iuv.shape[0], H - y), min(iuv.shape[1], W - x)
            full[y : y + h, x : x + w] = iuv[:h, :w]
            people.append(new_person(name, k, full, full[..., 0] > 0, score, tuple(mine[i][5] for i in g)))
    return people


