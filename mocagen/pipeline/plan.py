"""The build plan: which sequences and identities, split of each, clips, shards.

``make_plan(recipe, out_dir, probe)`` resolves the inputs, probes every motion
(sha256, frame count; bad files are recorded as skipped), splits by sequence and
identity and groups the (sequence, identity) clips into shard jobs. Everything is
decided here, before any rendering, from the inputs' content alone, so every
worker count and order renders the same shards.

Plan files written into ``OUT/plan/`` (docs/building.md, "Plan files"): ``recipe.json``,
``sequences.csv``, ``identities.csv``, ``identities.npz``, ``shards.json``,
``skipped.json``, ``split.json`` (split lists: usable as ``split.lists``), ``plan.json``.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mocagen.body import ground
from mocagen.errors import InputFileError, ShardError
from mocagen.files import atomic_path, json_loads, write_atomic
from mocagen.motion.corpus import sequence_group
from mocagen.pipeline.inputs import IdentityInput, MotionInput, resolve_input_path
from mocagen.recipe.load import recipe_hash, recipe_to_dict
from mocagen.recipe.schema import Recipe
from mocagen.retarget.cache import reader_version, transfer_version
from mocagen.sampling.split import (
    SplitPlan,
    make_split,
    read_split_lists,
    split_from_labels,
    write_split_lists,
)
from mocagen.shards.schema import (
    MANIFEST_NAME,
    PLAN_DIR,
    SHARD_DIR,
    SHARD_SUFFIX,
    SPLITS,
    shard_name,
)

# Planning estimate of compressed bytes a frame (decides shard rollover, so it is a
# constant, never measured at run time): per pixel for images, flat for ground truth.
# Measured on the demo (person 150-180 of 224 px): IUV 10.4 KB, depth 5.7 KB, face_id +
# barycentric 28.3 KB a frame at 224x224; ground truth 1.3 KB.
EST_BYTES_PER_PIXEL = {"iuv": 0.21, "depth": 0.12, "face_id": 0.57}
EST_GT_BYTES = 1400
EST_FPS_PER_WORKER = 200.0


@dataclass(frozen=True)
class SequenceEntry:
    index: int
    id: str
    path: str
    sha256: str
    clip_frames: int
    num_frames: int
    source_fps: float
    split: str
    joint_map: str  # the map the clip was retargeted with, "name:digest" (retarget.cache.used_map)
    cache: str  # its file in the output's clip cache (OUT/inputs/clips)
    group: str = ""  # split group (split.group_by, mocagen.motion.corpus); the id when none


@dataclass(frozen=True)
class ClipJob:
    sequence_index: int
    identity_index: int
    num_frames: int


@dataclass(frozen=True)
class ShardJob:
    split: str
    index: int
    name: str
    clips: tuple[ClipJob, ...]

    @property
    def num_frames(self) -> int:
        return sum(c.num_frames for c in self.clips)


@dataclass
class BuildPlan:
    recipe: Recipe
    recipe_hash: str
    template_path: str
    template_hash: str
    sequences: list[SequenceEntry]
    identity_ids: list[str]
    identity_split: list[str]
    betas: np.ndarray
    identity_source: str
    shards: list[ShardJob]
    skipped: list[dict[str, str]] = field(default_factory=list)
    # (N, 58) joint depth tolerance per identity (render.groundtruth), filled by prepare_plan.
    tolerances: np.ndarray | None = None
    transfer_version: str = field(default_factory=transfer_version)
    reader_version: str = field(default_factory=reader_version)
    ground_version: str = field(default_factory=lambda: str(ground.GROUND_VERSION))  # read when made (a test may bump it)

    def frames(self, split: str | None = None) -> int:
        return sum(s.num_frames for s in self.shards if split is None or s.split == split)

    def est_bytes_per_frame(self) -> float:
        return estimate_bytes_per_frame(self.recipe)

    @property
    def inputs_hash(self) -> str:
        """sha256 of the planned sequences (content, joint map, frames), identities and split."""
        doc = {"sequences": [_hashed(s) for s in self.sequences],
               "identities": self.identity_ids, "split": self.identity_split,
               "betas": hashlib.sha256(np.ascontiguousarray(self.betas).tobytes()).hexdigest(),
               "shards": [asdict(s) for s in self.shards]}
        return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()

    def hash_parts(self) -> dict[str, str]:
        """The parts of ``plan_hash``, as stored in plan.json."""
        return {"recipe_hash": self.recipe_hash, "template_hash": self.template_hash,
                "transfer_version": self.transfer_version, "reader_version": self.reader_version,
                "ground_version": self.ground_version, "inputs_hash": self.inputs_hash}

    @property
    def plan_hash(self) -> str:
        """sha256 of everything that decides the shards' content: recipe, template,
        retargeting (``TRANSFER_VERSION``), the motion readers (``READER_VERSION``), the
        grounding of each body (``GROUND_VERSION``) and the planned inputs."""
        return hashlib.sha256(json.dumps(self.hash_parts(), sort_keys=True).encode()).hexdigest()


def _hashed(seq: SequenceEntry) -> dict[str, Any]:
    """A sequence's part of inputs_hash: no paths (they differ between machines) and no
    group (what it decides, the split, is hashed; the grouping rule is in the recipe)."""
    doc = asdict(seq) | {"path": "", "cache": ""}
    doc.pop("group")
    return doc


def estimate_bytes_per_frame(recipe: Recipe) -> float:
    w, h = recipe.render.resolution
    return EST_GT_BYTES + sum(EST_BYTES_PER_PIXEL[c] * w * h for c in recipe.render.channels)


def frames_kept(clip_frames: int, stride: int, max_frames: int | None) -> int:
    n = len(range(0, clip_frames, stride))
    return n if max_frames is None else min(n, max_frames)


def group_shards(clips_by_split: dict[str, list[ClipJob]], frames_per_shard: int) -> list[ShardJob]:
    """Whole clips in plan order, a new shard when the next clip would pass the target."""
    shards: list[ShardJob] = []
    for split in SPLITS:
        current: list[ClipJob] = []
        frames = 0
        for clip in clips_by_split.get(split, []):
            if current and frames + clip.num_frames > frames_per_shard:
                idx = sum(1 for s in shards if s.split == split)
                shards.append(ShardJob(split, idx, shard_name(split, idx), tuple(current)))
                current, frames = [], 0
            current.append(clip)
            frames += clip.num_frames
        if current:
            idx = sum(1 for s in shards if s.split == split)
            shards.append(ShardJob(split, idx, shard_name(split, idx), tuple(current)))
    return shards


ProbeFn = Callable[[list[Any]], list[dict[str, Any]]]
Probed = tuple[MotionInput, dict[str, Any]]  # a motion input and its probe result


def unusable_clip(recipe: Recipe, path: str, probe: dict[str, Any]) -> str | None:
    """Why a readable clip is left out (sampling.min_clip_s, sampling.min_motion_deg), or None."""
    seconds = (int(probe["clip_frames"]) - 1) / 30.0
    if seconds < recipe.sampling.min_clip_s:
        return (f"{path}: expected a clip of at least {recipe.sampling.min_clip_s:g} s (sampling.min_clip_s), "
                f"found {seconds:.2f} s ({probe['clip_frames']} frames at 30 fps)")  # fmt: skip
    moved = float(probe.get("motion_deg", float("inf")))
    if moved < recipe.sampling.min_motion_deg:
        return (f"{path}: expected a joint to turn by at least {recipe.sampling.min_motion_deg:g} deg "
                f"(sampling.min_motion_deg), found {moved:.2f} deg (a rest or T-pose only file)")  # fmt: skip
    return None


def make_plan(recipe: Recipe, out_dir: Path, template_path: str, template_hash: str,
              motions: list[MotionInput], identities: IdentityInput, probes: list[dict[str, Any]]) -> BuildPlan:
    """Assemble the plan from resolved inputs and their probe results (one per motion:
    ``{"ok": True, "sha256", "clip_frames", "source_fps", "joint_map", "cache"}`` or ``{"ok": False, "reason"}``)."""
    good: list[Probed] = []
    skipped: list[dict[str, str]] = []
    for m, p in zip(motions, probes, strict=True):
        reason = p.get("reason") if not p["ok"] else unusable_clip(recipe, m.path, p)
        if reason is None:
            good.append((m, p))
        else:
            skipped.append({"input": m.path, "id": m.id, "stage": "motion", "reason": reason})
    if not good:
        first = skipped[0]["reason"] if skipped else "no motion inputs"
        raise InputFileError(recipe.source_path, "sources", "at least one usable motion",
                             f"none of {len(motions)} ({first})")
    if recipe.split.lists:
        good, identities, split = _apply_split_lists(recipe, good, identities, skipped)
    groups = [sequence_group(recipe.split.group_by, m.id, m.path) for m, _ in good]
    if not recipe.split.lists:
        split = make_split([m.id for m, _ in good], identities.ids, recipe.split.train_fraction,
                           recipe.sampling.shapes_per_sequence, recipe.seed, recipe.split.train_sequences,
                           recipe.split.train_identities, recipe.split.order, groups, recipe.split.test_groups)
    sequences = [
        SequenceEntry(i, m.id, m.path, p["sha256"], int(p["clip_frames"]),
                      frames_kept(int(p["clip_frames"]), recipe.sampling.frame_stride, recipe.sampling.max_frames),
                      float(p["source_fps"]), split.sequence_split[i], p["joint_map"], p["cache"], groups[i])
        for i, (m, p) in enumerate(good)
    ]
    clips: dict[str, list[ClipJob]] = {s: [] for s in SPLITS}
    for seq in sequences:
        for ident in split.assignments[seq.index]:
            clips[seq.split].append(ClipJob(seq.index, int(ident), seq.num_frames))
    per_shard = max(1, int(recipe.output.shard_size_mb * 1e6 // estimate_bytes_per_frame(recipe)))
    return BuildPlan(
        recipe=recipe, recipe_hash=recipe_hash(recipe), template_path=str(template_path),
        template_hash=template_hash, sequences=sequences, identity_ids=list(identities.ids),
        identity_split=list(split.identity_split), betas=np.asarray(identities.betas, np.float32),
        identity_source=identities.source, shards=group_shards(clips, per_shard), skipped=skipped,
    )


def _apply_split_lists(recipe: Recipe, good: list[Probed], identities: IdentityInput,
                       skipped: list[dict[str, str]]) -> tuple[list[Probed], IdentityInput, SplitPlan]:
    """Keep the sequences and identities a split-list file names, with its splits."""
    path = resolve_input_path(recipe, str(recipe.split.lists))
    lists = read_split_lists(path)
    kept: list[Probed] = []
    labels: list[str] = []
    for m, p in good:
        label, want = lists["sequences"].get(m.id), lists["sha256"].get(m.id)
        if label is None:
            skipped.append({"input": m.path, "id": m.id, "stage": "split", "reason": f"{m.id}: not in the split list {path}"})
        elif want and want != p["sha256"]:
            skipped.append({"input": m.path, "id": m.id, "stage": "split",
                            "reason": f"{m.path}: sha256 {p['sha256'][:16]}... differs from the split list's {want[:16]}..."})
        else:
            kept.append((m, p))
            labels.append(label)
    found = {m.id for m, _ in good}
    skipped += [{"input": i, "id": i, "stage": "split", "reason": f"{i}: listed in {path} but not among the motion inputs"}
                for i in sorted(set(lists["sequences"]) - found)]
    keep_ids = [k for k, i in enumerate(identities.ids) if i in lists["identities"]]
    missing = sorted(set(lists["identities"]) - set(identities.ids))
    if missing:
        raise InputFileError(path, "identities", "ids of the identity bank", f"{len(missing)} unknown, e.g. {missing[:3]}")
    sub = IdentityInput([identities.ids[k] for k in keep_ids], identities.betas[keep_ids], identities.source, {})
    id_labels = [lists["identities"][i] for i in sub.ids]
    return kept, sub, split_from_labels(labels, id_labels, recipe.sampling.shapes_per_sequence, recipe.seed)


def check_existing_plan(out_dir: Path, plan_hash: str, parts: dict[str, str] | None = None) -> None:
    """Before writing a plan into ``out_dir``: refuse a directory whose stored plan differs
    and has published shards (``shards/*.h5``), naming what changed among ``parts``
    (:meth:`BuildPlan.hash_parts`); a different plan no shard was published from (a build that
    stopped before its first shard) is replaced, and its manifest.json removed, so a
    corrected recipe can be rerun into the same directory."""
    existing = out_dir / PLAN_DIR / "plan.json"
    if not existing.is_file():
        return
    try:
        stored = json_loads(existing.read_text())
        stored = stored if isinstance(stored, dict) else {}
    except (OSError, ValueError):
        stored = {}
    old = stored.get("plan_hash")
    if old == plan_hash:
        return
    shards = sorted((out_dir / SHARD_DIR).glob("*" + SHARD_SUFFIX))
    if shards:
        raise ShardError(
            f"{out_dir}: holds the build of another plan ({str(old)[:12]} != {plan_hash[:12]}: "
            f"{_changes(stored, parts or {})} changed; {len(shards)} shards published); build into a new "
            "output.dir or delete this one"
        )
    manifest = out_dir / MANIFEST_NAME
    try:
        if manifest.is_file() and json_loads(manifest.read_text()).get("plan_hash") != plan_hash:
            manifest.unlink()
    except (OSError, ValueError, AttributeError):
        manifest.unlink(missing_ok=True)


_PART_NAMES = {"recipe_hash": "recipe", "template_hash": "template", "inputs_hash": "inputs"}


def _changes(stored: dict[str, Any], parts: dict[str, str]) -> str:
    """What differs between a stored plan.json and the new plan's ``parts``, in words."""
    found = []
    for key, new in parts.items():
        old = stored.get(key)
        if key == "transfer_version" and old != new:
            found.append(f"retargeting (TRANSFER_VERSION {old or 'unrecorded'} -> {new})")
        elif key == "reader_version" and old != new:
            found.append(f"motion readers (READER_VERSION {old or 'unrecorded'} -> {new})")
        elif key == "ground_version" and old != new:
            found.append(f"grounding (GROUND_VERSION {old or '1'} -> {new})")
        elif old is not None and old != new:
            found.append(_PART_NAMES.get(key, key))
    return ", ".join(found) or "recipe, inputs or template"


def write_plan(plan: BuildPlan, out_dir: Path) -> None:
    """Write the plan files into ``out_dir/plan`` (atomically each)."""
    d = out_dir / PLAN_DIR
    d.mkdir(parents=True, exist_ok=True)
    _atomic_text(d / "recipe.json", json.dumps({"recipe_hash": plan.recipe_hash, "recipe": recipe_to_dict(plan.recipe)}, indent=1, sort_keys=True))
    rows: list[list[Any]] = [["index", "id", "split", "sha256", "clip_frames", "num_frames", "source_fps", "path",
                              "joint_map", "group"]]  # fmt: skip
    rows += [[s.index, s.id, s.split, s.sha256, s.clip_frames, s.num_frames, s.source_fps, s.path, s.joint_map, s.group]
             for s in plan.sequences]
    _atomic_csv(d / "sequences.csv", rows)
    _atomic_csv(d / "identities.csv", [["index", "id", "split"]] + [[i, n, s] for i, (n, s) in enumerate(zip(plan.identity_ids, plan.identity_split, strict=True))])
    with atomic_path(d / "identities.npz") as tmp, open(tmp, "wb") as fh:
        arrays: dict[str, Any] = {"ids": np.array(plan.identity_ids), "betas": plan.betas, "split": np.array(plan.identity_split)}
        if plan.tolerances is not None:
            arrays["depth_tolerance"] = plan.tolerances.astype(np.float32)
        np.savez(fh, **arrays)
    shards = [{"name": s.name, "split": s.split, "index": s.index, "num_frames": s.num_frames,
               "clips": [[c.sequence_index, c.identity_index, c.num_frames] for c in s.clips]} for s in plan.shards]
    _atomic_text(d / "shards.json", json.dumps(shards, indent=0))
    _atomic_text(d / "skipped.json", json.dumps(plan.skipped, indent=1))
    write_split_lists(d / "split.json", [(q.id, q.split, q.sha256) for q in plan.sequences],
                      list(zip(plan.identity_ids, plan.identity_split, strict=True)))
    _atomic_text(d / "plan.json", json.dumps(plan_summary(plan), indent=1, sort_keys=True))


def plan_summary(plan: BuildPlan) -> dict[str, Any]:
    """Counts per split, estimated size and time (what ``--dry-run`` prints)."""
    per = {}
    for split in SPLITS:
        seqs = [s for s in plan.sequences if s.split == split]
        per[split] = {
            "sequences": len(seqs),
            "groups": len({s.group for s in seqs}),
            "identities": sum(1 for s in plan.identity_split if s == split),
            "clips": sum(len(s.clips) for s in plan.shards if s.split == split),
            "frames": plan.frames(split),
            "shards": sum(1 for s in plan.shards if s.split == split),
        }
    frames = plan.frames()
    workers = plan.recipe.parallel.workers or (os.cpu_count() or 1)
    return {
        "plan_hash": plan.plan_hash, **plan.hash_parts(),
        "identity_source": plan.identity_source, "group_by": plan.recipe.split.group_by, "splits": per, "frames": frames, "skipped": len(plan.skipped),
        "est_bytes_per_frame": round(plan.est_bytes_per_frame()),
        "est_bytes": int(frames * plan.est_bytes_per_frame()),
        "est_seconds": round(frames / (EST_FPS_PER_WORKER * workers), 1),
    }


def _atomic_text(path: Path, text: str) -> None:
    write_atomic(path, text + "\n")


def _atomic_csv(path: Path, rows: list[list[Any]]) -> None:
    buf = io.StringIO(newline="")
    csv.writer(buf).writerows(rows)
    write_atomic(path, buf.getvalue())
