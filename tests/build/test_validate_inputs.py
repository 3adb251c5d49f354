"""validate on a damaged manifest or plan, and with a bad ``--template``: a failed check or
one error line naming the file, never a pass or a traceback."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from procs import mocagen_env

from mocagen.qa.checks import validate_dataset


@pytest.fixture()
def dataset(tmp_path: Path, finished_build: tuple[Path, Path, Path]) -> Path:
    """A copy of the finished stub build, free to damage."""
    out = tmp_path / "ds"
    shutil.copytree(finished_build[2], out, symlinks=True)
    return out


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "mocagen", *args], capture_output=True, text=True,
                          env=mocagen_env(), timeout=300)


def _edit_manifest(out: Path, edit: object) -> None:
    path = out / "manifest.json"
    doc = json.loads(path.read_text())
    edit(doc)  # type: ignore[operator]
    path.write_text(json.dumps(doc))


def test_intact_dataset_passes_the_manifest_check(dataset: Path) -> None:
    found = {f.check: f for f in validate_dataset(dataset, sample=2)}
    assert found["manifest"].ok and "split counts agree with the shards" in found["manifest"].detail
    assert all(f.ok for f in found.values())


def test_manifest_without_splits_fails_validate_as_inspect_refuses_it(dataset: Path) -> None:
    _edit_manifest(dataset, lambda m: m.pop("splits"))
    res = _cli("validate", str(dataset), "--sample", "2")
    assert res.returncode == 1 and "Traceback" not in res.stderr, res.stdout + res.stderr
    fails = [line for line in res.stdout.splitlines() if line.startswith("FAIL")]
    assert len(fails) == 1
    assert fails[0].startswith(f"FAIL manifest: {dataset / 'manifest.json'}: splits: expected dict, found None; repair:")
    assert "FAILED" in res.stdout.splitlines()[-1]
    inspect = _cli("inspect", str(dataset))
    assert inspect.returncode == 1 and "splits: expected dict, found None" in inspect.stderr


def test_split_counts_against_the_shard_list(dataset: Path) -> None:
    def edit(m: dict) -> None:
        m["splits"]["train"]["frames"] += 1

    _edit_manifest(dataset, edit)
    found = {f.check: f for f in validate_dataset(dataset, sample=2)}["manifest"]
    assert not found.ok
    assert f"{dataset / 'manifest.json'}: splits.train: expected " in found.detail
    assert "frames (the shards listed), found" in found.detail


def test_damaged_sequences_csv_is_a_failed_check(dataset: Path) -> None:
    path = dataset / "plan" / "sequences.csv"
    n = len(path.read_text().splitlines())
    with open(path, "a") as fh:
        fh.write("x,y,z,,,,,\n")
    res = _cli("validate", str(dataset), "--sample", "2")
    assert res.returncode == 1 and "Traceback" not in res.stderr and res.stderr == "", res.stderr
    fails = [line for line in res.stdout.splitlines() if line.startswith("FAIL")]
    assert fails == [f"FAIL split.groups: {path}:{n + 1}: column 'index': expected a sequence index (int), "
                     f"found 'x'; {fails[0].split('; ', 1)[1]}"] and "repair: run 'mocagen build" in fails[0]


@pytest.mark.parametrize(("rows", "want"), [
    ("", ":1: expected a header row (index,id,split,...), found an empty file"),
    ("index,id,group\n0,a,g\n1,b\n", ":3: column 'group': expected a row of 3 fields, found 2"),
])  # fmt: skip
def test_sequences_csv_rows_that_do_not_parse(dataset: Path, rows: str, want: str) -> None:
    path = dataset / "plan" / "sequences.csv"
    path.write_text(rows)
    found = {f.check: f for f in validate_dataset(dataset, sample=2)}["split.groups"]
    assert not found.ok and found.detail.startswith(f"{path}{want}; repair:"), found.detail


def test_bad_template_option_is_one_error_line(dataset: Path, tmp_path: Path, tiny_template_path: Path) -> None:
    from mocagen.body.template import shipped_template_path

    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"\x00not a zip" * 20)
    cases = {
        "/nonexistent.npz": "/nonexistent.npz: expected a body template file (--template), found no such file",
        str(tmp_path): f"{tmp_path}: expected a body template file (--template), found a directory",
        str(junk): f"{junk}: expected a body template file (--template), found not a readable template .npz (",
        str(shipped_template_path()): f"{shipped_template_path()}:template_hash: expected ",
    }
    for path, want in cases.items():
        res = _cli("validate", str(dataset), "--sample", "2", "--template", path)
        lines = res.stderr.splitlines()
        assert res.returncode == 2 and res.stdout == "" and len(lines) == 1, res.stderr
        assert lines[0].startswith(f"error: {want}"), lines[0]
    assert "(the template of this dataset, manifest.json), found " in lines[0] and "--template out" in lines[0]
    good = _cli("validate", str(dataset), "--sample", "2", "--template", str(tiny_template_path))
    assert good.returncode == 0, good.stdout + good.stderr
    res = _cli("validate", str(dataset), "--sample", "0")
    assert res.returncode == 2 and res.stderr.startswith("error: mocagen validate: Invalid value for '--sample': 0 is not in"), res.stderr
