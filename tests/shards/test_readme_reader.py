"""The README's "Reading shards in Python" snippet runs as shown, on a built dataset."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[2] / "README.md"


@pytest.mark.gl
def test_readme_reader_snippet_runs(smoke_build: Path) -> None:
    from mocagen.shards.reader import open_dataset

    section = README.read_text().split("## Reading shards in Python", 1)[1].split("\n## ", 1)[0]
    (code,) = re.findall(r"```python\n(.*?)```", section, re.S)
    assert len(code.strip().splitlines()) <= 10 and '"out/demo"' in code
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code.replace('"out/demo"', repr(str(smoke_build))), "README.md", "exec"), {})
    lines = out.getvalue().splitlines()
    train = open_dataset(smoke_build)["train"]
    clips = train.clips()
    assert lines[0] == f"{len(train)} (224, 224, 3) (58, 2)" and len(train) == 56
    assert len(lines) == 1 + len(clips) == 1 + 14
    for line, clip in zip(lines[1:], clips, strict=True):
        assert line == f"{clip.sequence_id} {clip.identity_id} ({clip.num_frames}, 58, 3)"
