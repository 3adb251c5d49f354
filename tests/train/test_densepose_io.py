"""The COCO DensePose results JSON reader on bad detections: each is one InputFileError
naming the file, the detection and the key, expected vs found; image ids become file-name-safe
output NAMEs."""

from __future__ import annotations

import base64
import json

import cv2
import numpy as np
import pytest

from mocagen.errors import InputFileError
from mocagen.train.densepose_coco import image_name
from mocagen.train.densepose_io import read_people

H, W = 12, 8


def _detection(**changes):
    """A valid detection of a 12 x 8 px box (part 3 on its inner pixels), with ``changes``."""
    iuv = np.zeros((H, W, 3), np.uint8)
    iuv[2:10, 2:6] = (3, 100, 200)
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(iuv[..., ::-1]))  # PNG R = I, as PIL writes it
    det = {"image_id": 1, "category_id": 1, "bbox": [4, 5, W, H], "score": 0.9, "uv_shape": [3, H, W],
           "uv_data": base64.b64encode(buf.tobytes()).decode()}  # fmt: skip
    det.update(changes)
    return det


def _write(tmp_path, dets, name="res.json"):
    path = tmp_path / name
    path.write_text(json.dumps(dets))  # json writes NaN and Infinity, and reads them back
    return path


def _error(tmp_path, dets) -> str:
    with pytest.raises(InputFileError) as info:
        read_people(_write(tmp_path, dets))
    msg = str(info.value)
    assert "\n" not in msg
    return msg


def test_a_valid_detection_is_one_person(tmp_path):
    (person,) = read_people(_write(tmp_path, [_detection()]))
    assert person.name == "res" and person.pixels == 32 and person.iuv.shape == (5 + H, 4 + W, 3)


@pytest.mark.parametrize(("bbox", "found"), [
    ([float("nan"), 5, W, H], "expected [x, y, w, h] finite numbers, found [NaN, 5, 8, 12]"),
    ([4, 5, float("inf"), H], "expected [x, y, w, h] finite numbers, found [4, 5, Infinity, 12]"),
    ([4, 5, 0, 0], "expected w, h > 0, found [0, 0]"),
    ([4, 5, -W, -H], "expected w, h > 0, found [-8, -12]"),
    ([True, False, W, H], "expected [x, y, w, h] finite numbers, found [true, false, 8, 12]"),
])  # fmt: skip
def test_bbox_not_finite_or_empty_is_one_line(tmp_path, bbox, found):
    assert _error(tmp_path, [_detection(), _detection(bbox=bbox)]) == f"{tmp_path / 'res.json'}:[1].bbox: {found}"


@pytest.mark.parametrize(("shape", "found"), [
    (5, "expected [3, h, w] ints, found 5"),
    (None, "expected [3, h, w] ints, found None"),
    ([3, H], "expected [3, h, w] ints, found [3, 12]"),
    ([7, H, W], "expected [3, h, w] ints, found [7, 12, 8]"),
    ([3, H + 1, W], "expected [3, 12, 8] (the decoded uv_data), found [3, 13, 8]"),
])  # fmt: skip
def test_uv_shape_of_another_form_is_one_line(tmp_path, shape, found):
    assert _error(tmp_path, [_detection(uv_shape=shape)]) == f"{tmp_path / 'res.json'}:[0].uv_shape: {found}"


def test_uv_shape_must_agree_with_the_bbox(tmp_path):
    msg = _error(tmp_path, [_detection(bbox=[4, 5, 40, 30])])
    assert msg == f"{tmp_path / 'res.json'}:[0].uv_shape: expected [3, h, w] of the bbox's 30 x 40 px (within 1 px), found [3, 12, 8]"
    (person,) = read_people(_write(tmp_path, [_detection(bbox=[4.6, 5.2, W + 0.7, H - 0.4])]))  # a float box, rounded
    assert person.pixels == 32


@pytest.mark.parametrize(("score", "found"), [(float("nan"), "nan"), (float("inf"), "inf"), (1.5, "1.5"), (-0.1, "-0.1"),
                                              ("0.9", "'0.9'"), (True, "True")])  # fmt: skip
def test_score_not_a_probability_is_one_line(tmp_path, score, found):
    assert _error(tmp_path, [_detection(score=score)]) == f"{tmp_path / 'res.json'}:[0].score: expected a number in [0, 1], found {found}"


@pytest.mark.parametrize(("image_id", "found"), [([1], "[1]"), ({"a": 1}, '{"a": 1}'), (None, "None"), (2.5, "2.5"), (True, "True")])
def test_image_id_not_a_string_or_int_is_one_line(tmp_path, image_id, found):
    msg = _error(tmp_path, [_detection(), _detection(image_id=image_id)])
    assert msg == f"{tmp_path / 'res.json'}:[1].image_id: expected a string or an int, found {found}"


def test_image_ids_become_file_name_safe_names(tmp_path):
    dets = [_detection(image_id="x/../../escaped"), _detection(image_id="a/b"), _detection(image_id=7),
            _detection(image_id="..\\c:d"), _detection(image_id="é" * 100)]  # fmt: skip
    names = [q.name for q in read_people(_write(tmp_path, dets))]
    assert names == ["res-x_escaped", "res-a_b", "res-7", "res-_c_d", "res-_"]
    for name in names:
        assert "/" not in name and "\\" not in name and ".." not in name and ":" not in name
    assert image_name("res", "z" * 200) == "res-" + "z" * 64


def test_image_ids_of_one_name_are_refused(tmp_path):
    msg = _error(tmp_path, [_detection(image_id="a/b"), _detection(image_id="a_b")])
    assert msg == f"{tmp_path / 'res.json'}:image_id: expected image ids with distinct output names (res-a_b-K), found 'a/b' and 'a_b'"
    msg = _error(tmp_path, [_detection(image_id=1), _detection(image_id="1")])
    assert msg.endswith("found 1 and '1'")


@pytest.mark.parametrize(("text", "found"), [
    ("[" * 100_000 + "]" * 100_000, "unreadable JSON (arrays or objects nested too deeply: line 1 column 1 (char 0))"),
    ('{"a": ' * 50_000 + "1" + "}" * 50_000, "unreadable JSON (arrays or objects nested too deeply: line 1 column 1 (char 0))"),
    ("[{not json", "unreadable JSON (Expecting property name enclosed in double quotes: line 1 column 3 (char 2))"),
])  # fmt: skip
def test_unreadable_json_is_one_line(tmp_path, text, found):
    path = tmp_path / "res.json"
    path.write_text(text)
    with pytest.raises(InputFileError) as info:
        read_people(path)
    assert str(info.value) == f"{path}: expected a COCO DensePose results JSON, found {found}"
