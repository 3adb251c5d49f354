"""The channel registry (mocagen.shards.channels): agrees with the schema and docs/shards.md,
converts exactly; shards describe their joints and GL renderer."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from mocagen.errors import ShardError
from mocagen.shards.channels import (
    IMAGE_CHANNELS,
    RECIPE_CHANNELS,
    RENDER_OUTPUTS,
    depth_to_mm,
    render_outputs,
    stored_images,
)
from mocagen.shards.schema import CHANNELS, FRAME_FIELDS, GL_ATTRS, SHARD_ATTRS, SKELETON_ATTRS

SHARDS_DOC = Path(__file__).resolve().parents[2] / "docs" / "shards.md"


def _shards_section() -> str:
    """The schema section of docs/shards.md (between its section:schema markers)."""
    text = SHARDS_DOC.read_text()
    return text[text.index("<!-- section:schema -->") : text.index("<!-- /section:schema -->")]


def _table(section: str, header: str) -> list[list[str]]:
    """Rows (cells, stripped) of the markdown table whose header line starts with ``header``."""
    lines = section.splitlines()
    i = next(k for k, line in enumerate(lines) if line.startswith(header))
    rows = []
    for line in lines[i + 2 :]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip().strip("|").split("|")])
    return rows


def _shape(cell: str) -> tuple[int | str, ...]:
    inner = cell.strip("()").replace(" ", "")
    return tuple(int(d) if d.isdigit() else d for d in inner.split(",") if d)


def test_docs_dataset_table_agrees_with_registry_and_schema() -> None:
    rows = {r[0].strip("`"): r for r in _table(_shards_section(), "| dataset |")}
    assert list(rows) == list(FRAME_FIELDS)  # every field, in write order, images first
    for name, (_, dtype, shape, present, units, meaning) in rows.items():
        spec = FRAME_FIELDS[name]
        assert (dtype, _shape(shape)) == (spec.dtype, spec.shape), name
        assert present == ("always" if spec.channel in (None, "iuv") else f"channel `{spec.channel}`"), name
        if name in IMAGE_CHANNELS:
            c = IMAGE_CHANNELS[name]
            assert (units, meaning) == (c.units, c.doc), name


def test_docs_channel_table_agrees_with_registry() -> None:
    rows = _table(_shards_section(), "| channel |")
    assert [r[0].strip("`") for r in rows] == list(IMAGE_CHANNELS)
    for name, recipe, output, conversion in rows:
        c = IMAGE_CHANNELS[name.strip("`")]
        assert recipe == f"`{c.enabled_by}`"
        assert output == f"`{c.source}` {RENDER_OUTPUTS[c.source].dtype}"
        assert conversion == c.conversion


def test_schema_image_fields_are_the_registry() -> None:
    images = [f for f in FRAME_FIELDS.values() if f.is_image]
    assert [f.name for f in images] == list(IMAGE_CHANNELS) == ["iuv", "depth", "face_id", "barycentric"]
    for f in images:
        c = IMAGE_CHANNELS[f.name]
        assert (f.dtype, f.shape, f.channel) == (c.dtype, c.shape, c.enabled_by)
    assert CHANNELS == RECIPE_CHANNELS == ("iuv", "depth", "face_id")


def test_render_outputs_for_recipe_channels() -> None:
    assert render_outputs(["iuv"]) == ("iuv",)
    assert render_outputs(["iuv"], also=("iuv", "depth")) == ("iuv", "depth")
    assert render_outputs(["face_id", "iuv"]) == ("iuv", "face_id", "barycentric")
    assert render_outputs(["iuv", "depth", "face_id"]) == ("iuv", "depth", "face_id", "barycentric")


def test_depth_to_mm_rounds_and_clips() -> None:
    m = np.array([0.0, 0.0004, 0.0006, 1.2344, 1.2346, 65.535, 70.0], np.float32)
    np.testing.assert_array_equal(depth_to_mm(m), [0, 0, 1, 1234, 1235, 65535, 65535])
    assert depth_to_mm(m).dtype == np.uint16
    out = np.full(7, 9, np.uint16)
    assert depth_to_mm(m, out=out) is out and out[3] == 1234


def test_stored_images_convert_each_enabled_channel() -> None:
    rng = np.random.default_rng(0)
    images = {"iuv": rng.integers(0, 255, (2, 4, 5, 3), dtype=np.uint8), "depth": np.full((2, 4, 5), 2.5, np.float32),
              "face_id": np.full((2, 4, 5), 7, np.int32), "barycentric": np.full((2, 4, 5, 3), 1 / 3, np.float32)}
    only = stored_images(images, ["iuv"])
    assert list(only) == ["iuv"] and only["iuv"] is images["iuv"]
    out = stored_images(images, ["iuv", "depth", "face_id"])
    assert list(out) == ["iuv", "depth", "face_id", "barycentric"]
    for name, a in out.items():
        c = IMAGE_CHANNELS[name]
        assert a.dtype == np.dtype(c.dtype) and a.shape == (2, *(dict(H=4, W=5).get(d, d) for d in c.shape)), name
    assert int(out["depth"][0, 0, 0]) == 2500 and out["barycentric"][0, 0, 0, 0] == np.float16(1 / 3)


def test_writer_refuses_unknown_channels(tmp_path: Path) -> None:
    from mocagen.shards.writer import ShardWriter

    with pytest.raises(ShardError, match=r"channels: expected 'iuv' and others among \['iuv', 'depth', 'face_id'\], found \['iuv', 'normals'\]"):
        ShardWriter(tmp_path / "train-00000.h5", 8, 8, ("iuv", "normals"))
    assert not list(tmp_path.iterdir())


def test_docs_document_every_shard_attribute() -> None:
    section = _shards_section()
    missing = [k for k in SHARD_ATTRS if f"`{k}`" not in section]
    assert not missing


@pytest.mark.gl
def test_built_shards_describe_joints_and_renderer(smoke_build: Path) -> None:
    import h5py
    import hdf5plugin  # noqa: F401

    from mocagen.body.regressors import COCO17_NAMES, LSP14_JOINTS
    from mocagen.body.skeleton import JOINT_NAMES, SMPL24_INDEX
    from mocagen.render.iuv import gl_strings
    from mocagen.render.platforms import get_context
    from mocagen.shards.reader import open_dataset

    get_context().make_current()
    here = gl_strings()
    assert here["gl_renderer"] and here["gl_vendor"] and here["gl_version"]
    shards = sorted((smoke_build / "shards").glob("*.h5"))
    assert [p.name for p in shards] == ["test-00000.h5", "train-00000.h5"]
    for p in shards:
        with h5py.File(p, "r") as f:
            names = [str(n) for n in f.attrs["joint_names"]]
            assert len(names) == 58 and names == list(JOINT_NAMES)
            assert names[:3] == ["root", "pelvis", "left_hip"]
            idx = f.attrs["smpl24_index"]
            assert idx.dtype == np.int64 and idx.tolist() == SMPL24_INDEX.tolist()
            assert [names[i] for i in idx[[0, 15, 23]]] == ["pelvis", "head", "right_hand"]
            assert [str(n) for n in f.attrs["lsp14_names"]] == list(LSP14_JOINTS)
            assert [str(n) for n in f.attrs["coco17_names"]] == list(COCO17_NAMES)
            assert {k: str(f.attrs[k]) for k in GL_ATTRS} == here
    ds = open_dataset(smoke_build)
    assert ds.joint_names == JOINT_NAMES and ds["train"].joint_names == JOINT_NAMES
    assert ds.smpl24_index.tolist() == SMPL24_INDEX.tolist()
    assert ds.lsp14_names[13] == "head_top" and ds.coco17_names[0] == "nose" and len(ds.coco17_names) == 17
    assert ds.gl_renderers == [here] and ds["test"].gl_renderers == [here]
    log = json.loads((smoke_build / "build_log.json").read_text())
    assert log["gl"] == [here]
    assert set(SKELETON_ATTRS) | set(GL_ATTRS) <= set(ds["train"].shards[0].attrs)


def test_reader_names_a_missing_description(tmp_path: Path) -> None:
    from mocagen.shards.reader import read_shard_meta
    from mocagen.shards.writer import ShardWriter

    path = tmp_path / "train-00000.h5"
    w = ShardWriter(path, 4, 4, ("iuv",), attrs={"split": "train", "shard_index": 0, "lsp14_names": ("a", "b")})
    w.close()
    meta = read_shard_meta(path)
    assert meta.described("lsp14_names") == ("a", "b")
    with pytest.raises(ShardError, match=re.escape(f"{path}: attribute 'joint_names': expected it")):
        meta.described("joint_names")
