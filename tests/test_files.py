"""mocagen.files: atomic publishing (temp file, fsync, rename, fsync of the directory),
one sha256 of a file, and no hand-written copy of either elsewhere in the package."""

from __future__ import annotations

import ast
import hashlib
import os
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import mocagen
from mocagen import files
from mocagen.files import atomic_path, fsync_dir, not_a_file, publish, sha256_file, write_atomic

PACKAGE = Path(mocagen.__file__).parent


def _fsync_recorder(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Replace os.fsync by one that records 'dir' or 'file' for each call, then syncs."""
    kinds: list[str] = []
    real = os.fsync

    def fake(fd: int) -> None:
        kinds.append("dir" if stat.S_ISDIR(os.fstat(fd).st_mode) else "file")
        real(fd)

    monkeypatch.setattr(os, "fsync", fake)
    return kinds


def test_write_atomic_bytes_and_text(tmp_path: Path) -> None:
    p = tmp_path / "a.json"
    assert write_atomic(p, '{"x": 1}\r\n') == p
    assert p.read_bytes() == b'{"x": 1}\r\n'  # text as is, no newline translation
    write_atomic(p, b"\x00\xff")
    assert p.read_bytes() == b"\x00\xff"
    write_atomic(p, "h\u00e9", encoding="latin-1")
    assert p.read_bytes() == b"h\xe9"
    assert sorted(q.name for q in tmp_path.iterdir()) == ["a.json"]


def test_file_and_directory_are_fsynced(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    kinds = _fsync_recorder(monkeypatch)
    write_atomic(tmp_path / "a.txt", "hello")
    assert kinds == ["file", "dir"]
    kinds.clear()
    with atomic_path(tmp_path / "b.npz", suffix=".npz") as tmp:
        np.savez(tmp, x=np.arange(3))
    assert kinds == ["file", "dir"]
    assert np.load(tmp_path / "b.npz")["x"].tolist() == [0, 1, 2]
    kinds.clear()
    fsync_dir(tmp_path)
    assert kinds == ["dir"]


def test_exception_leaves_old_file_and_no_temp(tmp_path: Path) -> None:
    p = tmp_path / "manifest.json"
    p.write_text("old")
    with pytest.raises(RuntimeError, match="disk on fire"):
        with atomic_path(p) as tmp:
            assert tmp.parent == tmp_path and tmp.name.startswith("manifest.json.") and tmp.name.endswith(".incomplete")
            tmp.write_text("new, half writ")  # the writer fails midway
            raise RuntimeError("disk on fire")
    assert p.read_text() == "old"
    assert [q.name for q in tmp_path.iterdir()] == ["manifest.json"]


def test_failing_fsync_publishes_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    p = tmp_path / "plan.json"
    p.write_text("old")

    def broken(fd: int) -> None:
        raise OSError(5, "Input/output error")

    monkeypatch.setattr(os, "fsync", broken)
    with pytest.raises(OSError, match="Input/output error"):
        write_atomic(p, "new")
    assert p.read_text() == "old"
    assert [q.name for q in tmp_path.iterdir()] == ["plan.json"]


def test_failed_rename_removes_temp(tmp_path: Path) -> None:
    target = tmp_path / "d"
    (target / "x").mkdir(parents=True)  # a non-empty directory cannot be replaced by a file
    with pytest.raises(OSError):
        write_atomic(target, "data")
    assert sorted(q.name for q in tmp_path.iterdir()) == ["d"]


def test_two_temp_names_differ(tmp_path: Path) -> None:
    a, b = files.temp_path(tmp_path / "x.h5"), files.temp_path(tmp_path / "x.h5")
    assert a != b and a.name.startswith(f"x.h5.{os.getpid()}-")


def test_publish_moves_a_finished_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    kinds = _fsync_recorder(monkeypatch)
    src = tmp_path / "x.h5.123-abcdef.incomplete"
    src.write_bytes(b"shard")
    publish(src, tmp_path / "x.h5")
    assert (tmp_path / "x.h5").read_bytes() == b"shard" and not src.exists()
    assert kinds == ["file", "dir"]


def test_sha256_file(tmp_path: Path) -> None:
    data = np.random.default_rng(0).bytes(3 * 1000 + 17)
    p = tmp_path / "blob"
    p.write_bytes(data)
    want = hashlib.sha256(data).hexdigest()
    assert sha256_file(p) == want
    assert sha256_file(p, block=1000) == want  # several blocks, a short last one
    (tmp_path / "empty").write_bytes(b"")
    assert sha256_file(tmp_path / "empty") == "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855"


def test_imports_nothing_heavy() -> None:
    code = ("import sys, mocagen.files; "
            "print(sorted(m for m in ('numpy', 'torch', 'h5py', 'moderngl', 'warp', 'anny', 'scipy') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


# The one module that renames, and a child script that runs without the mocagen package
# (it hands a temporary .npz to its parent, which reads it only after a clean exit).
_RENAME_ALLOWED = {"files.py", "motion/_ufbx_child.py"}


def _offences(path: Path) -> list[str]:
    """Direct renames and fsyncs in one module: os.replace/os.rename/os.fsync/shutil.move
    and Path.replace(x)/Path.rename(x) (one positional argument, unlike str.replace)."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)):
            continue
        attr, owner = node.func.attr, node.func.value
        name = owner.id if isinstance(owner, ast.Name) else None
        if (name, attr) in {("os", "replace"), ("os", "rename"), ("os", "fsync"), ("shutil", "move")}:
            found.append(f"{name}.{attr}")
        elif attr in ("replace", "rename") and name not in ("os", "shutil") and len(node.args) == 1 and not node.keywords:
            found.append(f".{attr}(x)")
    return found


def test_no_other_module_renames_or_fsyncs() -> None:
    bad = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).as_posix()
        if rel in _RENAME_ALLOWED:
            continue
        if found := _offences(path):
            bad[rel] = found
    assert bad == {}, f"publish files through mocagen.files (write_atomic / atomic_path / publish): {bad}"


def test_offence_finder_finds_copies(tmp_path: Path) -> None:
    p = tmp_path / "m.py"
    p.write_text("import os\nos.replace(a, b)\ntmp.replace(path)\nPath(t).rename(p)\nos.fsync(fd)\n"
                 "s.replace('a', 'b')\ndataclasses.replace(x, a=1)\n")
    assert _offences(p) == ["os.replace", ".replace(x)", ".rename(x)", "os.fsync"]


def test_clean_with_block_publishes_shard(tmp_path: Path) -> None:
    pytest.importorskip("h5py")
    from mocagen.shards.writer import ShardWriter

    path = tmp_path / "train-00000.h5"
    with ShardWriter(path, 8, 6) as w:
        rng = np.random.default_rng(0)
        frames = {f.name: rng.integers(0, 5, (3, *f.resolved_shape(8, 6))).astype(f.dtype) for f in w.fields}
        w.add_clip(frames, 0, 0, "s", "i")
    assert w.info is not None and w.info.num_frames == 3
    assert [q.name for q in tmp_path.iterdir()] == ["train-00000.h5"]
    assert w.info.sha256 == sha256_file(path)


def test_with_block_closing_inside_publishes_once(tmp_path: Path) -> None:
    pytest.importorskip("h5py")
    from mocagen.shards.writer import ShardWriter

    path = tmp_path / "train-00000.h5"
    with ShardWriter(path, 8, 6) as w:
        info = w.close()
    assert info.num_frames == 0 and info.sha256 == sha256_file(path)
    assert [q.name for q in tmp_path.iterdir()] == ["train-00000.h5"]


def test_a_link_is_kept_and_its_file_replaced(tmp_path: Path) -> None:
    (tmp_path / "real.json").write_text("old")
    (tmp_path / "link.json").symlink_to("real.json")
    write_atomic(tmp_path / "link.json", "new")
    assert (tmp_path / "link.json").is_symlink() and (tmp_path / "real.json").read_text() == "new"
    assert sorted(q.name for q in tmp_path.iterdir()) == ["link.json", "real.json"]


def test_a_directory_or_a_missing_folder_is_named(tmp_path: Path) -> None:
    (tmp_path / "d").mkdir()
    with pytest.raises(IsADirectoryError) as exc:
        write_atomic(tmp_path / "d", "x")
    assert exc.value.filename == str(tmp_path / "d") and "found a directory" in exc.value.strerror
    with pytest.raises(FileNotFoundError) as missing:
        write_atomic(tmp_path / "no" / "x.json", "x")
    assert missing.value.filename == str(tmp_path / "no" / "x.json")  # the name asked for, not the temporary one
    assert sorted(q.name for q in tmp_path.iterdir()) == ["d"]


@pytest.mark.skipif(not Path("/dev/full").exists() or not Path("/dev/null").exists(), reason="no /dev/full or /dev/null here")
def test_a_device_is_written_in_place_and_stays_a_device() -> None:
    write_atomic("/dev/null", "x" * 100)
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)
    with pytest.raises(OSError) as full:
        write_atomic("/dev/full", "x" * 100)
    assert full.value.filename == "/dev/full" and stat.S_ISCHR(os.stat("/dev/full").st_mode)


def test_not_a_file_says_what_stands_there(tmp_path: Path) -> None:
    os.mkfifo(tmp_path / "pipe.bvh")
    (tmp_path / "loop.bvh").symlink_to(tmp_path / "loop.bvh")
    (tmp_path / "dangling.bvh").symlink_to(tmp_path / "gone.bvh")
    (tmp_path / "dir.bvh").mkdir()
    (tmp_path / "file.bvh").write_text("x")
    found = {name: not_a_file(tmp_path / name) for name in ("pipe.bvh", "loop.bvh", "dangling.bvh", "dir.bvh",
                                                             "file.bvh", "missing.bvh")}  # fmt: skip
    assert found == {"pipe.bvh": "a FIFO (named pipe)", "loop.bvh": "a symbolic link that loops or points nowhere",
                     "dangling.bvh": "a symbolic link that loops or points nowhere", "dir.bvh": "a directory",
                     "file.bvh": "a regular file", "missing.bvh": "no such file"}  # fmt: skip
    assert not_a_file("/dev/null") == "a device"


def test_motions_check_names_a_fifo_without_reading_it(tmp_path: Path) -> None:
    os.mkfifo(tmp_path / "walk.bvh")
    proc = subprocess.run([sys.executable, "-m", "mocagen", "motions", "check", str(tmp_path / "walk.bvh")],
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode != 0
    assert f"{tmp_path / 'walk.bvh'}: expected an existing motion file, found a FIFO (named pipe)" in proc.stdout + proc.stderr


def test_special_files_finds_fifos_and_links_to_them_without_opening(tmp_path):
    from mocagen.files import special_files

    (tmp_path / "plan" / "deep").mkdir(parents=True)
    (tmp_path / "ok.json").write_text("{}")
    (tmp_path / "plan" / "a.csv").write_text("x")
    for p in (tmp_path / "top.fifo", tmp_path / "plan" / "deep" / "b.csv"):
        os.mkfifo(p)
    (tmp_path / "plan" / "link").symlink_to(tmp_path / "top.fifo")
    (tmp_path / "plan" / "dangling").symlink_to(tmp_path / "nowhere")
    found = special_files(tmp_path)  # a read of any of them would wait: none is opened
    assert found == [tmp_path / "plan" / "link", tmp_path / "plan" / "deep" / "b.csv", tmp_path / "top.fifo"]
    assert special_files(tmp_path, ["ok.json", "plan", "missing"]) == found[:2]  # the link below plan/ too


def test_read_regular_refuses_a_fifo_at_once(tmp_path):
    import errno

    from mocagen.files import read_regular

    (tmp_path / "a.json").write_bytes(b'{"x": 1}\r\n')
    assert read_regular(tmp_path / "a.json") == b'{"x": 1}\r\n'  # bytes as stored
    os.mkfifo(tmp_path / "p.json")
    with pytest.raises(OSError) as info:  # open() would wait for a writer here
        read_regular(tmp_path / "p.json")
    assert info.value.errno == errno.EINVAL and info.value.filename == str(tmp_path / "p.json")
    assert info.value.strerror == "expected a regular file, found a FIFO (named pipe)"
