"""The shard job: what a worker (joblib process or Dask worker) runs for one planned shard.

``run_shard_task(task)`` renders the clips of one planned shard into a file of its
own (``shards/NAME.h5.PID-RANDOM.incomplete``), checks that the build driver is still
alive and publishes it as ``shards/NAME`` with a sidecar ``shards/NAME.json``
(sha256, counts, skipped clips). A worker whose driver is gone stops (see
``mocagen.pipeline.lock``) and publishes nothing. A shard already published is
reused as is, which is how a resumed build skips finished work. Progress (frames
done) is written to ``shards/.progress/NAME`` (``mocagen.pipeline.progress``) so the
driver can show frames/s on any backend sharing the output directory.
"""

from __future__ import annotations

import json
import logging
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from mocagen.errors import InputFileError, RenderError, ShardError, first_line
from mocagen.files import json_loads, sha256_file, write_atomic
from mocagen.motion.clip import RetargetedClip
from mocagen.pipeline.disk_full import disk_full_error, keep_broken_file, mute_freed_h5py_errors
from mocagen.pipeline.lock import DriverLink, ensure_driver, guard_driver, release_driver
from mocagen.pipeline.progress import PROGRESS_DIR, ProgressFile
from mocagen.pipeline.worker import prepare_render_worker, rss_mb, worker_template
from mocagen.recipe.schema import Recipe
from mocagen.render.frames import (
    ClipInput,
    ClipState,
    prepare_clip,
    render_clip,
    skeleton_attrs,
)
from mocagen.retarget.cache import load_clip
from mocagen.sampling.camera import camera_rng, sample_clip_camera
from mocagen.sampling.frames import frame_indices
from mocagen.sampling.offsets import apply_pose_offsets
from mocagen.shards.integrity import metadata_digest
from mocagen.shards.schema import SHARD_DIR, Compression
from mocagen.shards.writer import ShardWriter

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ShardTask:
    """Everything one shard job needs; plain picklable data (sent to Dask workers)."""

    out_dir: str
    name: str
    split: str
    index: int
    clips: tuple[ClipInput, ...]
    recipe: Recipe
    recipe_hash: str
    template_path: str
    template_hash: str
    planned_frames: int = 0
    driver: DriverLink | None = None


def read_sidecar(path: Path) -> dict[str, Any] | None:
    try:
        data = json_loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    return data if isinstance(data, dict) else None


def _write_json(path: Path, data: Any) -> None:
    write_atomic(path, json.dumps(data, indent=1, sort_keys=True))


def _reuse(final: Path, sidecar: Path) -> dict[str, Any] | None:
    """The record of a published shard, or None when it must be rendered again.

    No sidecar (a crash between the rename and the sidecar write, or deleted): rebuilt from
    the file, if its sha256 is the one ``manifest.json`` records (when there is one). A record
    whose sha256 differs from the file, or an unreadable file: the shard is damaged; it is
    deleted and rendered again.
    """
    import h5py
    import hdf5plugin  # noqa: F401 - Zstd shards

    info = read_sidecar(sidecar)
    digest = sha256_file(final)
    if info is not None and info.get("sha256") == digest:
        if "meta_sha256" not in info:  # a record without the metadata digest: add it
            info["meta_sha256"] = metadata_digest(final)
            _write_json(sidecar, info)
        return info
    if info is None:
        info = _manifest_record(final)
    if info is not None and info.get("sha256") != digest:
        log.warning("%s: sha256 differs from its record; rendering it again", final)
        final.unlink(missing_ok=True)
        return None
    try:
        with h5py.File(final, "r", locking=False) as f:
            seq = f["clips/sequence_index"][:]
            ident = f["clips/identity_index"][:]
            info = {"name": final.name, "sha256": digest, "bytes": final.stat().st_size,
                    "num_frames": int(f.attrs["num_frames"]), "num_clips": int(f.attrs["num_clips"]),
                    "sequences": sorted({int(s) for s in seq}), "identities": sorted({int(i) for i in ident}),
                    "skipped": json_loads(f.attrs.get("skipped", "[]"))}
        info["meta_sha256"] = metadata_digest(final)
    except Exception as exc:  # noqa: BLE001 - any failure of a damaged file: render it again
        log.warning("%s: unreadable (%s); rendering it again", final, first_line(exc))
        final.unlink(missing_ok=True)
        return None
    _write_json(sidecar, info)
    return info


def _manifest_record(final: Path) -> dict[str, Any] | None:
    """The entry of shard ``final`` in its dataset's ``manifest.json``, when there is one."""
    try:
        doc = json_loads((final.parent.parent / "manifest.json").read_text())
        return next((s for s in doc["shards"] if isinstance(s, dict) and s.get("name") == final.name), None)
    except (OSError, ValueError, KeyError, TypeError):
        return None


def run_shard_task(task: ShardTask) -> dict[str, Any]:
    """Render and publish one shard (or reuse it). Returns its sidecar record plus
    ``status`` ("written" / "reused"), ``seconds``, ``max_rss_mb``, ``pid``."""
    t0 = time.monotonic()
    shard_dir = Path(task.out_dir) / SHARD_DIR
    final = shard_dir / task.name
    sidecar = shard_dir / (task.name + ".json")
    guard_driver(task.driver)
    mute_freed_h5py_errors()
    try:
        reused = _reuse(final, sidecar) if final.is_file() else None
        if reused is not None:
            return {**reused, "status": "reused", "seconds": 0.0, "max_rss_mb": rss_mb(), "pid": os.getpid()}
        prepare_render_worker(task.recipe.parallel)
        info = _publish_shard(task, final)
        peak = info.pop("peak_rss_mb")
        _write_json(sidecar, info)
    except (OSError, RuntimeError) as exc:
        full = disk_full_error(exc, final)
        if full is None:
            raise
        keep_broken_file(exc)
        raise full from exc
    finally:
        release_driver(task.driver)
    return {**info, "status": "written", "seconds": time.monotonic() - t0, "max_rss_mb": peak, "pid": os.getpid()}


def _publish_shard(task: ShardTask, final: Path) -> dict[str, Any]:
    """Write the shard under a name no other writer uses (``NAME.h5.PID-RANDOM.incomplete``),
    then rename it to ``final`` if the driver is still alive (a file of a dead build is
    deleted, never published)."""
    info = _write_shard(task, final, lambda: ensure_driver(task.driver, final.name))
    return {**info, "name": final.name}


def _write_shard(task: ShardTask, final: Path, before_publish: Callable[[], None]) -> dict[str, Any]:
    from mocagen.render.engines import get_renderer

    r = task.recipe
    template = worker_template(task.template_path, task.template_hash)
    w, h = r.render.resolution
    renderer = get_renderer(r.render.engine, template, w, h, tuple(r.render.channels), r.render.platform)
    attrs = {"template_hash": task.template_hash, "atlas_version": int(template.atlas_version),
             "recipe_hash": task.recipe_hash, "split": task.split,
             "shard_index": task.index, **skeleton_attrs(template), **renderer.gl_strings}
    writer = ShardWriter(final, h, w, r.render.channels, Compression(**asdict(r.output.compression)), attrs)
    progress = ProgressFile(final.parent / PROGRESS_DIR / task.name, task.driver)
    skipped: list[dict[str, str]] = []
    try:
        for clip in task.clips:
            reason = _write_clip(writer, task.name, template, renderer, r, clip, progress)
            if reason:
                skipped.append({"input": clip.sequence_id, "identity": clip.identity_id, "stage": "render", "reason": reason})
        writer.set_attrs(skipped=json.dumps(skipped, sort_keys=True))
        info = writer.close(before_publish)
    except BaseException:
        writer.abort()
        progress.done()
        raise
    progress.done()
    return {**asdict(info), "skipped": skipped, "gl": dict(renderer.gl_strings),
            "peak_rss_mb": max(progress.peak_rss_mb, rss_mb())}


def prepare_recipe_clip(template: Any, recipe: Recipe, clip: ClipInput, motion: RetargetedClip) -> ClipState:
    """The recipe's frames of ``clip`` (sampling.frames) and its camera (sampling.camera),
    handed to the renderer's ``prepare_clip``. The camera is drawn from the clip as
    retargeted, so every body of a sequence shares it (``sampling.camera.per``). A train-split
    clip gets its body's joint offsets (``sampling.pose_offsets``) after the camera is drawn."""
    s = recipe.sampling
    frames = frame_indices(motion.num_frames, s.frame_stride, s.max_frames)
    rng = camera_rng(recipe.seed, s.camera, clip.sequence_id, clip.identity_id)
    camera = sample_clip_camera(rng, s.camera, motion.root_translation[frames], recipe.render.resolution[0])
    if clip.split == "train":
        motion = apply_pose_offsets(motion, template, s.pose_offsets, recipe.seed, clip.sequence_id, clip.identity_id)
    return prepare_clip(template, clip, motion, frames, camera)


def _write_clip(writer: ShardWriter, name: str, template: Any, renderer: Any, r: Recipe,
                clip: ClipInput, progress: ProgressFile) -> str | None:
    """Write one clip; returns None, or the reason it was skipped (non-strict builds)."""
    try:
        state = prepare_recipe_clip(template, r, clip, load_clip(clip.cache))
    except (InputFileError, RenderError) as exc:
        if r.strict:
            raise InputFileError(clip.sequence_id, None, None, f"{exc} (identity {clip.identity_id}; strict build)") from exc
        return str(exc)
    writer.begin_clip(clip.sequence_index, clip.identity_index, clip.sequence_id, clip.identity_id)
    try:
        for batch in render_clip(state, renderer, tuple(r.render.channels), r.render.resolution[0]):
            writer.add_frames(batch)
            progress.add(len(batch["iuv"]))
    except RenderError as exc:
        # prepare_clip checked the framing; failing now is not a bad input but a fault.
        raise ShardError(f"{name}: {clip.sequence_id} / {clip.identity_id}: {exc}") from exc
    writer.end_clip()
    return None


__all__ = ["ShardTask", "prepare_recipe_clip", "run_shard_task"]
