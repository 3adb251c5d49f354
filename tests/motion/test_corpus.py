"""Split groups of motion files (mocagen.motion.corpus): corpus layouts and annotations."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mocagen.motion.corpus import GROUP_MODES, sequence_group

CASES = [  # (sequence id, source, subject, content)
    ("cmu/01/01_03.fbx", "cmu", "cmu:01", "cmu:01"),
    ("131_03.bvh", "cmu", "cmu:131", "cmu:131"),
    ("bvh/cmu_mb/1_01.bvh", "cmu", "cmu:01", "cmu:01"),
    ("b/dataset-1_walk_happy_001.bvh", "bandai", "bandai:dataset-1_walk", "bandai:walk"),
    ("b/dataset-2_walk_normal_004.bvh", "bandai", "bandai:dataset-2_walk", "bandai:walk"),
    ("b/dataset-2_raise-up-both-hands_active_002.bvh", "bandai", "bandai:dataset-2_raise-up-both-hands",
     "bandai:raise-up-both-hands"),
    ("synth-2019-00012.bvh", "synth:2019", "synth-2019-00012.bvh", "synth-2019-00012.bvh"),
    ("fbx/mixamo_skin/Standard_Walk.fbx", "other:fbx", "other:fbx/mixamo_skin", "fbx/mixamo_skin/Standard_Walk.fbx"),
    ("walk.bvh", "other", "walk.bvh", "walk.bvh"),
]  # fmt: skip


@pytest.mark.parametrize(("seq_id", "source", "subject", "content"), CASES)
def test_layouts(tmp_path: Path, seq_id: str, source: str, subject: str, content: str) -> None:
    path = tmp_path / seq_id  # no annotation next to it: names decide
    got = {mode: sequence_group(mode, seq_id, path) for mode in GROUP_MODES}
    assert got == {"none": seq_id, "source": source, "subject": subject, "content": content}


def _bandai(root: Path, name: str, content_index: int | str) -> Path:
    (root / "cfg").mkdir(parents=True, exist_ok=True)
    (root / "data").mkdir(exist_ok=True)
    (root / "cfg" / "content_label.txt").write_text("dataset-1_walk\ndataset-1_run\ndataset-1_bow\n")
    bvh = root / "data" / name
    bvh.write_text("HIERARCHY\n")
    bvh.with_suffix(".json").write_text(json.dumps({"content": content_index, "style": 0}))
    return bvh


def test_bandai_annotation_decides_content(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    root = tmp_path / "Bandai-Namco-Research-Motiondataset-1"
    agree = _bandai(root, "dataset-1_run_happy_001.bvh", 1)
    assert sequence_group("content", "x", agree) == "bandai:run"
    differ = _bandai(root, "dataset-1_walk_sad_002.bvh", 2)  # annotation says bow
    assert sequence_group("content", "x", differ) == "bandai:bow"
    assert "annotation content 'bow' differs from the file name's 'walk'" in caplog.text
    for bad in (7, "walk"):  # out of range, not an index: the file name decides
        odd = _bandai(root, "dataset-1_walk_old_003.bvh", bad)
        assert sequence_group("content", "x", odd) == "bandai:walk"
    for text in ("{not json", '{"content": ' * 5_000 + "1" + "}" * 5_000):  # malformed, nested too deeply
        odd.with_suffix(".json").write_text(text)
        assert sequence_group("content", "x", odd) == "bandai:walk"
