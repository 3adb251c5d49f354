"""``mocagen validate OUT``: a built dataset against its manifest, its schema, its split
and, on a sample of frames, its own pixels.

Checks (each yields Findings; any failed one makes validate exit non-zero):

0. manifest: the keys of ``manifest.json`` that inspect and the reader use, each of its
   type, and the per-split counts agreeing with the shard list.
1. files: every shard the manifest lists exists with its sha256 and size; no
   ``*.incomplete`` left; no unlisted shard.
2. schema: what the reader checks when it opens a shard (``mocagen.shards.header``: metadata
   digest, schema version, every dataset of the schema with its dtype and shape, clip table
   contiguous, frame-reading attributes against the manifest), template / recipe hash =
   manifest's, per-frame ids agreeing with the clip table.
3. split: sequences and identities of train and test are disjoint (from the frames), and
   so are the split groups of their sequences (plan/sequences.csv ``group``).
4. ground truth, on ``sample`` frames: camera algebra (R orthonormal, joints3d_cam = R
   joints3d_world + t, joints2d = K projection, weak-perspective residual), FK (the
   template posed with pose/shape/root_translation gives joints3d_world), IUV value
   ranges, and the render checks of ``mocagen.render.groundtruth`` (joints on their
   parts; face_id + barycentrics reproject to their pixel; visibility vs depth).
   Pixel checks are skipped for ``render.engine: stub`` builds (not IUV renderings).

A ``template_path`` that is missing, unreadable or another template than the dataset's is
one InputFileError naming it, before any check runs.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from mocagen.errors import InputFileError, MocagenError, ShardError, TemplateError
from mocagen.files import json_loads, not_a_file, read_regular, sha256_file, special_files
from mocagen.qa.findings import Finding
from mocagen.qa.gtchecks import check_ground_truth
from mocagen.shards.integrity import damaged, read_rows, repair_hint
from mocagen.shards.reader import read_manifest
from mocagen.shards.schema import (
    FRAME_FIELDS,
    INCOMPLETE_SUFFIX,
    MANIFEST_KEYS,
    PLAN_DIR,
    SCHEMA_VERSION,
    SHARD_DIR,
    SHARD_SUFFIX,
    SPLIT_COUNTS,
)


def _joined(bad: list[str], out: Path) -> str:
    """Up to 5 problems in one line, the repair text once at the end."""
    hint = repair_hint(out)
    shown = [b.replace(f"; {hint}", "") for b in bad[:5]]
    return "; ".join(shown) + (f" (and {len(bad) - 5} more)" if len(bad) > 5 else "") + f"; {hint}"


def check_manifest(out: Path, manifest: dict[str, Any]) -> list[Finding]:
    """Each key of MANIFEST_KEYS of its type; each split's shard and frame counts those of
    the shards the manifest lists for it."""
    path = out / "manifest.json"
    bad = [f"{path}: {key}: expected {kind.__name__}, found {manifest.get(key)!r}"[:240]
           for key, kind in MANIFEST_KEYS.items() if not isinstance(manifest.get(key), kind)]
    splits = manifest.get("splits")
    for name, v in (splits.items() if isinstance(splits, dict) else ()):
        if not isinstance(v, dict) or not all(isinstance(v.get(k), int) for k in SPLIT_COUNTS):
            bad.append(f"{path}: splits.{name}: expected {', '.join(SPLIT_COUNTS)} counts, found {str(v)[:80]!r}")
            continue
        mine = [s for s in manifest["shards"] if s.get("split") == name]
        frames = sum(s.get("num_frames", 0) for s in mine if isinstance(s.get("num_frames"), int))
        if (v["shards"], v["frames"]) != (len(mine), frames):
            bad.append(f"{path}: splits.{name}: expected {len(mine)} shards and {frames} frames (the shards listed), "
                       f"found {v['shards']} shards and {v['frames']} frames")
    detail = _joined(bad, out) if bad else f"{len(MANIFEST_KEYS)} keys of their types, split counts agree with the shards"
    return [Finding("manifest", not bad, detail)]


def check_files(out: Path, manifest: dict[str, Any]) -> list[Finding]:
    found: list[Finding] = []
    shard_dir = out / SHARD_DIR
    bad = []
    for s in manifest["shards"]:
        p = shard_dir / s["name"]
        if not p.is_file():
            bad.append(f"{s['name']} {'is a directory' if p.is_dir() else 'missing'}")
        elif p.stat().st_size != s.get("bytes") or sha256_file(p) != s.get("sha256"):
            bad.append(f"{s['name']} sha256/size differs from the manifest")
    detail = _joined(bad, out) if bad else ""
    found.append(Finding("hashes", not bad, detail or f"{len(manifest['shards'])} shards match manifest sha256"))
    listed = {s["name"] for s in manifest["shards"]}
    extra = sorted(p.name for p in shard_dir.glob("*" + SHARD_SUFFIX) if p.name not in listed)
    partial = sorted(p.name for p in shard_dir.glob("*" + INCOMPLETE_SUFFIX))
    found.append(Finding("leftovers", not extra and not partial,
                         f"unlisted {extra[:5]}, partial {partial[:5]} (a build into this dir was interrupted: "
                         f"{repair_hint(out)})"
                         if extra or partial else "no unlisted or partial shard files"))
    return found


def _shard_schema(path: Path, entry: dict[str, Any], manifest: dict[str, Any]) -> list[str]:
    """What the reader checks when it opens the shard (metadata digest, schema, attributes
    against the manifest), then hashes against the manifest and per-frame ids against the clip table."""
    from mocagen.shards.header import read_shard_meta
    from mocagen.shards.integrity import h5py_module

    meta = read_shard_meta(path, str(entry.get("split", "")), entry, manifest)
    errs = [f"{key} differs from the manifest" for key in ("template_hash", "recipe_hash")
            if str(meta.attrs.get(key)) != manifest.get(key)]
    seq = np.repeat([c.sequence_index for c in meta.clips], [c.num_frames for c in meta.clips])
    ids = np.repeat([c.identity_index for c in meta.clips], [c.num_frames for c in meta.clips])
    with h5py_module().File(path, "r", locking=False) as f:
        same = [np.array_equal(want, read_rows(f, path, name, ())) for name, want in
                (("sequence_index", seq), ("identity_index", ids))]
    if not all(same):
        errs.append("per-frame sequence/identity ids disagree with the clip table")
    return errs


def check_schema(out: Path, manifest: dict[str, Any]) -> list[Finding]:
    bad = []
    for s in manifest["shards"]:
        p = out / SHARD_DIR / s["name"]
        if not p.is_file():
            continue
        try:
            bad += [f"{s['name']}: {e}" for e in _shard_schema(p, s, manifest)]
        except ShardError as exc:
            bad.append(str(exc))
        except Exception as exc:  # noqa: BLE001 - changed since the header was read
            bad.append(str(damaged(p, "HDF5 header", exc)))
    detail = _joined(bad, out) if bad else f"{len(manifest['shards'])} shards follow schema v{SCHEMA_VERSION}"
    return [Finding("schema", not bad, detail)]


def check_split(dataset: Any) -> list[Finding]:
    seen: dict[str, tuple[set[int], set[int]]] = {}
    for split in dataset.splits:
        clips = dataset[split].clips()
        seen[split] = ({c.sequence_index for c in clips}, {c.identity_index for c in clips})
    names = sorted(seen)
    bad = []
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            shared_seq = seen[a][0] & seen[b][0]
            shared_id = seen[a][1] & seen[b][1]
            if shared_seq or shared_id:
                bad.append(f"{a}/{b} share {len(shared_seq)} sequences, {len(shared_id)} identities")
    counts = ", ".join(f"{s}: {len(seen[s][0])} sequences, {len(seen[s][1])} identities" for s in names)
    return [Finding("split", not bad, "; ".join(bad) or f"disjoint by sequence and identity ({counts})")]


def check_groups(out: Path, dataset: Any) -> list[Finding]:
    """No split group (plan/sequences.csv ``group``, split.group_by) on both sides, from the
    sequences the shards' frames hold; nothing to check for a plan without the column."""
    import csv

    path = out / PLAN_DIR / "sequences.csv"
    try:
        group = read_sequence_groups(path)
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        return [Finding("split.groups", False, f"{path}: unreadable ({exc})")]
    except ShardError as exc:
        return [Finding("split.groups", False, f"{exc}; {repair_hint(out)}")]
    if group is None:
        return []
    seen: dict[str, set[str]] = {}
    for split in dataset.splits:
        seen[split] = {group.get(c.sequence_index, f"<sequence {c.sequence_index} not in the plan>")
                       for c in dataset[split].clips()}  # fmt: skip
    names = sorted(seen)
    bad = []
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            shared = sorted(seen[a] & seen[b])
            if shared:
                bad.append(f"{a}/{b} share {len(shared)} groups ({', '.join(shared[:3])}{' ...' if len(shared) > 3 else ''})")
    counts = ", ".join(f"{s}: {len(seen[s])}" for s in names)
    return [Finding("split.groups", not bad, "; ".join(bad) or f"no group on both sides (groups {counts})")]


def read_sequence_groups(path: Path) -> dict[int, str] | None:
    """Sequence index -> split group of a plan's ``sequences.csv``; None when it has no
    ``group`` column. A row that does not parse is a ShardError naming its line and column."""
    import csv

    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        columns = reader.fieldnames
        if not columns:
            raise ShardError(f"{path}:1: expected a header row (index,id,split,...), found an empty file")
        if "group" not in columns:
            return None
        if "index" not in columns:
            raise ShardError(f"{path}:1: expected an 'index' column, found the columns {list(columns)}")
        groups: dict[int, str] = {}
        for row in reader:
            text = row.get("index")
            try:
                index = int(str(text))
            except ValueError:
                raise ShardError(f"{path}:{reader.line_num}: column 'index': expected a sequence index (int), "
                                 f"found {text!r}") from None
            if row.get("group") is None:
                fields = sum(v is not None for k, v in row.items() if k is not None)
                raise ShardError(f"{path}:{reader.line_num}: column 'group': expected a row of {len(columns)} "
                                 f"fields, found {fields}")
            groups[index] = str(row["group"])
    return groups


def load_recipe_of(out: Path) -> dict[str, Any]:
    try:
        return dict(json_loads(read_regular(out / PLAN_DIR / "recipe.json"))["recipe"])
    except (OSError, KeyError, json.JSONDecodeError):
        return {}


def find_template(out: Path, manifest: dict[str, Any], path: str | None = None) -> Any:
    """The dataset's template (by hash), from ``path``, the recipe's, or the cached one; None if absent."""
    from mocagen.body.template import default_template_path, load_template

    recipe = load_recipe_of(out)
    candidates = [path, (recipe.get("sources") or {}).get("template"), str(default_template_path())]
    for c in candidates:
        if c and Path(c).is_file():
            try:
                t = load_template(c)
            except MocagenError:
                continue
            if t.content_hash == manifest["template_hash"]:
                return t
    return None


def given_template(path: str, manifest: dict[str, Any]) -> Any:
    """The template file named by ``--template``: InputFileError naming it when it is missing,
    unreadable, or not the template the dataset was built with (manifest template_hash)."""
    from mocagen.body.template import load_template

    what = "a body template file (--template)"
    if not Path(path).is_file():
        raise InputFileError(path, None, what, not_a_file(path))
    try:
        template = load_template(path)
    except TemplateError as exc:
        raise InputFileError(path, None, what, str(exc).removeprefix(f"{path}: ")) from None
    want = manifest.get("template_hash")
    if isinstance(want, str) and template.content_hash != want:
        raise InputFileError(path, "template_hash", f"{want[:12]}... (the template of this dataset, manifest.json)",
                             f"{template.content_hash[:12]}...", "pass the template it was built with, or leave "
                             "--template out")  # fmt: skip
    return template


def validate_dataset(out_dir: str | Path, sample: int = 24, template_path: str | None = None) -> list[Finding]:
    """Run every check; see the module docstring."""
    from mocagen.shards.reader import open_dataset

    out = Path(out_dir)
    special = special_files(out) if out.is_dir() else []
    if special:  # reading it would wait for a writer that never comes
        raise ShardError(f"{special[0]}: expected a file (a build writes it), found {not_a_file(special[0])}; "
                         f"move it away; {repair_hint(out)}")  # fmt: skip
    manifest = read_manifest(out)
    given = given_template(template_path, manifest) if template_path is not None else None
    findings = check_manifest(out, manifest) + check_files(out, manifest) + check_schema(out, manifest)
    if not all(f.ok for f in findings):
        return findings
    ds = open_dataset(out)
    try:
        findings += check_split(ds) + check_groups(out, ds)
        template = given if given is not None else find_template(out, manifest)
        engine = (load_recipe_of(out).get("render") or {}).get("engine", "gl")
        findings += check_ground_truth(ds, template, sample, pixels=engine != "stub")
    finally:
        ds.close()
    return findings


__all__ = ["FRAME_FIELDS", "Finding", "validate_dataset"]
