"""Shard jobs: what a worker (joblib process or Dask worker) runs.

``run_shard_task(task)`` renders the clips of one planned shard into a file of its
own (``shards/NAME.h5.PID-RANDOM.incomplete``), checks that the build driver is still
alive and publishes it as ``shards/NAME`` with a sidecar ``shards/NAME.json``
(sha256, counts, skipped clips). A worker whose driver is gone stops (see
``mocagen.pipeline.lock``) and publishes nothing. A shard already published is
reused as is, which is how a resumed build skips finished work. Progress (frames
done) is written to ``shards/.progress/NAME`` so the driver can show frames/s on any
backend sharing the output directory.
"""

from __future__ import annotations

import errno
import json
import logging
import os
import resource
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mocagen.errors import (
    InputFileError,
    MocagenError,
    RenderError,
    ShardError,
    TemplateError,
    first_line,
)
from mocagen.files import sha256_file, write_atomic
from mocagen.pipeline.lock import (
    DriverLink,
    check_driver,
    ensure_driver,
    guard_driver,
    release_driver,
)
from mocagen.recipe.schema import Recipe
from mocagen.render.frames import (
    ClipInput,
    ClipMotion,
    ClipState,
    prepare_clip,
    render_clip,
    skeleton_attrs,
)
from mocagen.retarget.cache import cache_path, clip_key, load_clip, read_or_retarget, used_map
from mocagen.sampling.camera import camera_rng, sample_clip_camera
from mocagen.sampling.frames import frame_indices
from mocagen.shards.integrity import metadata_digest
from mocagen.shards.schema import SHARD_DIR, Compression
from mocagen.shards.writer import ShardWriter

PROGRESS_DIR = ".progress"
log = logging.getLogger(__name__)
_TEMPLATES: dict[str, Any] = {}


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


def worker_template(path: str, expected_hash: str) -> Any:
    """The process's template (loaded once); TemplateError if it is not the planned one."""
    if path not in _TEMPLATES:
        from mocagen.body.template import load_template

        _TEMPLATES[path] = load_template(path)
    t = _TEMPLATES[path]
    if t.content_hash != expected_hash:
        raise TemplateError(f"{path}: template hash {t.content_hash[:12]} differs from the plan's {expected_hash[:12]}; "
                            "every worker must see the same template file")
    return t


def _prepare_worker(task: ShardTask) -> None:
    """Render-worker setup of mocagen.render (malloc tuning; LP_NUM_THREADS=0 when the
    workers fill the machine's cores). Dask workers are assumed to fill their machine."""
    from mocagen.render.platforms import prepare_worker  # no GL is loaded by this import

    r = task.recipe.parallel
    cores = os.cpu_count() or 1
    busy = cores if (r.backend == "dask" or r.scheduler) else (r.workers or cores)
    prepare_worker(busy)


def read_sidecar(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text())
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
                    "skipped": json.loads(f.attrs.get("skipped", "[]"))}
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
        doc = json.loads((final.parent.parent / "manifest.json").read_text())
        return next((s for s in doc["shards"] if isinstance(s, dict) and s.get("name") == final.name), None)
    except (OSError, ValueError, KeyError, TypeError):
        return None


_DISK_FULL = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)


def disk_full_error(exc: BaseException, path: str | os.PathLike[str]) -> ShardError | None:
    """A one-line ShardError naming the file when ``exc`` (or its cause) is a full disk
    (ENOSPC, EDQUOT, EFBIG, also as h5py reports it: an OSError or RuntimeError whose text
    has HDF5's ``errno = 28``); None for any other error."""
    seen: BaseException | None = exc
    while seen is not None:
        text = str(seen)
        if (isinstance(seen, OSError) and seen.errno in _DISK_FULL) or (
                isinstance(seen, (OSError, RuntimeError)) and _is_disk_full_text(text)):
            where = getattr(seen, "filename", None) or path
            return ShardError(f"{where}: no space left on device; free space (or build into another output.dir) "
                              "and rerun the same command to resume")
        seen = seen.__cause__ or seen.__context__
    return None


def _is_disk_full_text(text: str) -> bool:
    return "No space left on device" in text or "errno = 28" in text or "Disk quota exceeded" in text


def _mute_freed_h5py_errors() -> None:
    """After a full disk, every h5py object of the aborted file prints its failed flush
    (a traceback through sys.excepthook, then "Exception ignored" through
    sys.unraisablehook) when freed, some while the error is raised; the shard error says
    it once. Only messages of a full disk are muted."""
    if getattr(sys.unraisablehook, "_mocagen", False):
        return
    prev_unraisable, prev_except = sys.unraisablehook, sys.excepthook

    def unraisable(info: Any) -> None:
        if not _is_disk_full_text(str(info.exc_value)):
            prev_unraisable(info)

    def excepthook(kind: type[BaseException], value: BaseException, tb: Any) -> None:
        if not _is_disk_full_text(str(value)):
            prev_except(kind, value, tb)

    unraisable._mocagen = True  # type: ignore[attr-defined]
    sys.unraisablehook, sys.excepthook = unraisable, excepthook


_BROKEN: list[BaseException] = []


def _keep_broken_file(exc: BaseException) -> None:
    """Keep the h5py objects of a file that failed on a full disk alive (``exc`` holds them
    through its frames): HDF5 crashes (SIGSEGV) freeing them. The process then ends with
    status 1, the status of this error, without the interpreter's teardown."""
    if not _BROKEN:
        import atexit

        atexit.register(_exit_without_teardown)
    _BROKEN.append(exc)


def _exit_without_teardown() -> None:
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(ShardError.exit_code)


class _Progress:
    def __init__(self, path: Path, driver: DriverLink | None = None) -> None:
        self.path = path
        self.driver = driver
        self.frames = 0
        self.last = 0.0
        self.peak_rss_mb = _rss_mb()
        path.parent.mkdir(parents=True, exist_ok=True)

    def add(self, n: int) -> None:
        check_driver(self.driver, self.path.name)
        self.frames += n
        now = time.monotonic()
        if now - self.last > 0.5:
            self.last = now
            self.peak_rss_mb = max(self.peak_rss_mb, _rss_mb())
            try:
                self.path.write_text(str(self.frames))
            except OSError:
                pass

    def done(self) -> None:
        self.path.unlink(missing_ok=True)


def run_shard_task(task: ShardTask) -> dict[str, Any]:
    """Render and publish one shard (or reuse it). Returns its sidecar record plus
    ``status`` ("written" / "reused"), ``seconds``, ``max_rss_mb``, ``pid``."""
    t0 = time.monotonic()
    shard_dir = Path(task.out_dir) / SHARD_DIR
    final = shard_dir / task.name
    sidecar = shard_dir / (task.name + ".json")
    guard_driver(task.driver)
    _mute_freed_h5py_errors()
    try:
        reused = _reuse(final, sidecar) if final.is_file() else None
        if reused is not None:
            return {**reused, "status": "reused", "seconds": 0.0, "max_rss_mb": _rss_mb(), "pid": os.getpid()}
        _prepare_worker(task)
        info = _publish_shard(task, final)
        peak = info.pop("peak_rss_mb")
        _write_json(sidecar, info)
    except (OSError, RuntimeError) as exc:
        full = disk_full_error(exc, final)
        if full is None:
            raise
        _keep_broken_file(exc)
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
    progress = _Progress(final.parent / PROGRESS_DIR / task.name, task.driver)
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
            "peak_rss_mb": max(progress.peak_rss_mb, _rss_mb())}


def prepare_recipe_clip(template: Any, recipe: Recipe, clip: ClipInput, motion: ClipMotion) -> ClipState:
    """The recipe's frames of ``clip`` (sampling.frames) and its camera (sampling.camera),
    handed to the renderer's ``prepare_clip``. The camera is drawn from the clip as
    retargeted, so every body of a sequence shares it (``sampling.camera.per``)."""
    s = recipe.sampling
    frames = frame_indices(motion.num_frames, s.frame_stride, s.max_frames)
    rng = camera_rng(recipe.seed, s.camera, clip.sequence_id, clip.identity_id)
    camera = sample_clip_camera(rng, s.camera, motion.root_translation[frames], recipe.render.resolution[0])
    return prepare_clip(template, clip, motion, frames, camera)


def _write_clip(writer: ShardWriter, name: str, template: Any, renderer: Any, r: Recipe,
                clip: ClipInput, progress: _Progress) -> str | None:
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


def _rss_mb() -> float:
    """Resident memory of this process now, MB (VmRSS; ru_maxrss would include a forked
    parent's peak, e.g. a driver that had anny loaded)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return round(int(line.split()[1]) / 1024.0, 1)
    except OSError:
        pass
    return round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1)


def check_task_error(exc: BaseException, task: ShardTask) -> MocagenError:
    """Wrap an unexpected worker exception into a ShardError naming the shard."""
    if isinstance(exc, MocagenError):
        return exc
    return ShardError(f"{task.out_dir}/{SHARD_DIR}/{task.name}: shard job failed: {type(exc).__name__}: {exc}")


__all__ = ["ShardTask", "run_shard_task"]


CLIP_CACHE_DIR = Path("inputs") / "clips"  # the output's retargeted-clip cache (mocagen.retarget.cache)


@dataclass(frozen=True)
class ProbeTask:
    """One motion input to probe: path, expected sha256 (manifest) and the cache settings."""

    path: str
    expected_sha256: str | None
    out_dir: str
    template_path: str
    template_hash: str
    joint_map: str
    driver: DriverLink | None = None


def probe_motion(task: ProbeTask) -> dict[str, Any]:
    """sha256 and frame count of a motion, retargeted once into the output's clip cache.

    Returns ``{"ok": True, "sha256", "clip_frames", "source_fps", "joint_map", "cache",
    "motion_deg"}`` or ``{"ok": False, "reason"}`` for a bad input (never raises for one).
    """

    guard_driver(task.driver)
    target: Path | None = None
    try:
        if not os.path.isfile(task.path):
            raise InputFileError(task.path, None, "an existing motion file", "no such file")
        digest = sha256_file(task.path)
        if task.expected_sha256 and digest != task.expected_sha256:
            raise InputFileError(task.path, "sha256", f"{task.expected_sha256[:16]}... (manifest)", f"{digest[:16]}...")
        template = worker_template(task.template_path, task.template_hash)
        key = clip_key(digest, task.template_hash, task.joint_map)
        target = cache_path(key, Path(task.out_dir) / CLIP_CACHE_DIR)
        clip = read_or_retarget(task.path, template, key, target, task.joint_map)
    except MocagenError as exc:
        return {"ok": False, "reason": str(exc)}
    except OSError as exc:
        full = disk_full_error(exc, target or task.out_dir)
        if full is not None:
            raise full from exc
        return {"ok": False, "reason": f"{task.path}: {type(exc).__name__}: {exc}"}
    except Exception as exc:  # noqa: BLE001 - a reader bug on one bad file must not stop the build
        return {"ok": False, "reason": f"{task.path}: {type(exc).__name__}: {exc}"}
    finally:
        release_driver(task.driver)
    return {"ok": True, "sha256": digest, "clip_frames": clip.num_frames, "source_fps": clip.source_fps,
            "joint_map": used_map(clip), "cache": str(target), "motion_deg": motion_range_deg(clip.theta)}


def motion_range_deg(theta: np.ndarray) -> float:
    """How far the clip moves: the largest angle (degrees) between any joint's rotation in
    any frame and in frame 0, root excluded. theta: (T, 58, 3) axis-angle. A T-pose-only
    file gives 0."""
    from mocagen.geometry.rotations import axis_angle_to_matrix

    rot = axis_angle_to_matrix(np.asarray(theta[:, 1:], np.float64))
    rel = np.einsum("tjab,jcb->tjac", rot, rot[0])
    cos = (np.trace(rel, axis1=-2, axis2=-1) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))).max(initial=0.0))


def identity_tolerances(args: tuple[str, str, np.ndarray]) -> np.ndarray:
    """(n, 58) joint depth tolerances of (template path, hash, betas (n, 50))."""
    from mocagen.render.frames import identity_tolerance

    path, digest, betas = args
    template = worker_template(path, digest)
    return np.stack([identity_tolerance(template, b) for b in betas]) if len(betas) else np.zeros((0, 58))
