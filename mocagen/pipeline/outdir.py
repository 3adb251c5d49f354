"""The output directory of a build: what it may hold, and whether a build may write it.

A build refuses, in one line before any work, a directory it cannot write, one whose
build entries are of the wrong kind (the lock or the manifest a directory, ``shards/``
a file, a FIFO, socket or device anywhere in the build's tree: reading or writing one would
wait for another process) and, without ``force``, one holding files no build writes.
``validate`` refuses the same entries in the same words.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from mocagen.errors import RecipeError
from mocagen.files import not_a_file, special_files
from mocagen.pipeline.lock import LOCK_NAME
from mocagen.pipeline.progress import PROGRESS_DIR
from mocagen.recipe.schema import Recipe
from mocagen.shards.schema import INCOMPLETE_SUFFIX, SHARD_DIR

# What a directory holding a mocagen build may contain (anything else: not ours).
BUILD_DIRS = frozenset({"plan", "shards", "inputs"})
BUILD_FILES = frozenset({LOCK_NAME, "manifest.json", "build_log.json"})
BUILD_ENTRIES = BUILD_DIRS | BUILD_FILES


def foreign_entries(out_dir: Path) -> list[str]:
    """Entries of ``out_dir`` that no mocagen build writes, sorted ([] if it is empty,
    missing, or holds a build). A directory with any build entry counts as a build."""
    try:
        names = sorted(p.name for p in Path(out_dir).iterdir())
    except FileNotFoundError:
        return []
    if not names or BUILD_ENTRIES.intersection(names):
        return []
    return names


def misplaced_entries(out_dir: Path) -> list[tuple[Path, str]]:
    """(path, what a build expects there) for each build entry of ``out_dir`` of the wrong kind:
    a directory where the build writes a file (the lock, the manifest, a shard or its record)
    or anything else where it keeps a directory (``plan/``, ``shards/``, ``inputs/``)."""
    out = Path(out_dir)
    bad = [(out / n, "a directory") for n in sorted(BUILD_DIRS) if (out / n).exists() and not (out / n).is_dir()]
    bad += [(out / n, "a file") for n in sorted(BUILD_FILES) if (out / n).is_dir()]
    shards = out / "shards"
    if shards.is_dir():
        bad += [(p, "a file") for p in sorted(shards.iterdir()) if p.name.endswith((".h5", ".h5.json")) and p.is_dir()]
    return bad + [(p, "a file") for p in special_entries(out)]


def special_entries(out_dir: Path) -> list[Path]:
    """The FIFOs, sockets and devices among the build's files of ``out_dir`` (the lock, the
    manifest, the build log) and anywhere below its build directories (``special_files``)."""
    return special_files(out_dir, sorted(BUILD_ENTRIES))


def clean_partials(out: Path) -> None:
    shard_dir = out / SHARD_DIR
    if shard_dir.is_dir():
        for p in shard_dir.glob("*" + INCOMPLETE_SUFFIX):
            p.unlink(missing_ok=True)
        prog = shard_dir / PROGRESS_DIR
        if prog.is_dir():
            for p in prog.iterdir():
                p.unlink(missing_ok=True)


def unwritable(out: Path, write_test: bool = True) -> str | None:
    """Why nothing can be written into ``out`` (or created there), or None when it can.
    ``write_test=False`` (``--dry-run``): permission bits only, no file is created."""
    probe = out
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    try:
        readonly = bool(os.statvfs(probe).f_flag & os.ST_RDONLY)
    except OSError:
        readonly = False
    if readonly:
        return "on a read-only file system" + ("" if probe == out else f" (at {probe})")
    if probe != out:  # created by the build: its nearest existing parent must take new entries
        if not probe.is_dir():
            return f"not creatable: {probe} is a file, not a directory"
        return None if os.access(probe, os.W_OK | os.X_OK) else f"not creatable: {probe} is not writable"
    if not write_test:
        return None if os.access(out, os.W_OK | os.X_OK) else "not writable (permission denied)"
    try:  # a real write: permission bits do not stop root, an ACL or a full quota may
        fd, name = tempfile.mkstemp(prefix=".mocagen-write-test-", dir=out)
        os.close(fd)
        os.unlink(name)
    except OSError as exc:
        return f"not writable ({exc.strerror or exc})"
    return None


def check_output_dir(recipe: Recipe, out: Path, force: bool, write_test: bool = True) -> None:
    """Refuse, in one RecipeError line, an output.dir a build may not write (module docstring);
    ``write_test=False`` (``--dry-run``) creates nothing there."""
    if out.exists() and not out.is_dir():
        raise RecipeError(f"{recipe.source_path}: output.dir: expected a directory, found the file {out}")
    why = unwritable(out, write_test)
    if why:
        raise RecipeError(f"{recipe.source_path}: output.dir: expected a directory mocagen can write, found {out} {why}; "
                          "build into another output.dir (a finished dataset on read-only storage is read as is: "
                          "mocagen validate, inspect, preview, open_dataset)")
    misplaced = misplaced_entries(out) if out.is_dir() else []
    if misplaced:
        path, want = misplaced[0]
        found = "a file" if path.is_file() else not_a_file(path)
        raise RecipeError(f"{recipe.source_path}: output.dir: expected {want} at {path} (a build writes it), found "
                          f"{found}; move it away and rerun the same command, or build into another output.dir")
    other = [] if force else foreign_entries(out)
    if other:
        shown = ", ".join(repr(n) for n in other[:3]) + (f" and {len(other) - 3} more" if len(other) > 3 else "")
        raise RecipeError(f"{recipe.source_path}: output.dir: expected a new or empty directory or one of a mocagen "
                          f"build, found {out} holding {shown}; pass --force to build into it anyway")
