"""The build: recipe -> inputs -> plan -> shard jobs -> workers -> manifest.

``build(recipe)`` is what ``mocagen build RECIPE`` runs, holding the output directory's
lock throughout (``lock.BuildLock``; a directory with other files is refused unless
``force``, ``outdir``):

1. inputs: motion files (globs / manifest / built-in clips), identity bank, template;
2. probe every motion (``probe``: sha256, retarget once into ``OUT/inputs/clips``; bad
   ones skipped);
3. plan: split by sequence and identity, (sequence, identity) clips, shard jobs;
   written to ``OUT/plan/`` (refused if the directory holds a different plan);
4. run the shard jobs (``shard_job``; serial, joblib processes or Dask, ``executors``),
   reusing published shards;
5. ``manifest.json`` (deterministic) and ``build_log.json`` (timings, memory), ``manifest``.

``build(recipe, dry_run=True)`` stops after step 3 and writes nothing: no lock is taken
(a build holding it is still refused), the output's caches are read but not written, and
built-in clips missing there are synthesized into a temporary folder that is removed.
"""

from __future__ import annotations

import fnmatch
import tempfile
import threading
import time
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from mocagen.errors import InputFileError, RecipeError
from mocagen.pipeline.disk_full import disk_full_error
from mocagen.pipeline.executors import (
    check_scheduler,
    effective_workers,
    run_local,
    run_serial,
    run_tasks,
)
from mocagen.pipeline.inputs import resolve_identities, resolve_motions
from mocagen.pipeline.lock import BuildLock, DriverLink
from mocagen.pipeline.manifest import (
    driver_max_rss_mb,
    manifest_doc,
    write_build_log,
    write_manifest,
)
from mocagen.pipeline.outdir import check_output_dir, clean_partials
from mocagen.pipeline.plan import (
    BuildPlan,
    check_existing_plan,
    make_plan,
    plan_summary,
    write_plan,
)
from mocagen.pipeline.probe import ProbeTask, probe_motion
from mocagen.pipeline.progress import TIMELINE_NAME, Progress, tick
from mocagen.pipeline.shard_job import ShardTask, prepare_recipe_clip
from mocagen.pipeline.tolerances import plan_tolerances
from mocagen.pipeline.worker import worker_template
from mocagen.recipe.schema import Recipe
from mocagen.render.frames import ClipInput

__all__ = ["BuildResult", "build", "prepare_plan", "recipe_frames", "shard_tasks"]


@dataclass(frozen=True)
class BuildResult:
    """out_dir, the plan, the manifest dict (None for a dry run), skipped inputs, timings."""

    out_dir: Path
    plan: BuildPlan
    manifest: dict[str, Any] | None
    skipped: list[dict[str, Any]]
    seconds: float
    frames_rendered: int
    stages: dict[str, float] = field(default_factory=dict)

    @property
    def summary(self) -> dict[str, Any]:
        return plan_summary(self.plan)


class StageClock:
    """Wall seconds of each build stage (``build_log.json`` "stages")."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        t0 = time.monotonic()
        try:
            yield
        finally:
            self.seconds[name] = round(self.seconds.get(name, 0.0) + time.monotonic() - t0, 3)


def _template_path(recipe: Recipe) -> str:
    from mocagen.body.template import default_template_path
    from mocagen.pipeline.inputs import resolve_input_path

    if not recipe.sources.template:
        return str(default_template_path())
    path = resolve_input_path(recipe, recipe.sources.template)
    if not path.is_file():
        raise RecipeError(f"{recipe.source_path}: sources.template: expected an existing template file, "
                          f"found no file {recipe.sources.template!r}")
    return str(path.resolve())


def prepare_plan(recipe: Recipe, driver: DriverLink | None = None, clock: StageClock | None = None,
                 dry_run: bool = False) -> BuildPlan:
    """Stages 1-3 without writing the plan: resolve inputs, probe motions, plan. Under
    ``strict`` the first bad input raises InputFileError. ``driver``: the build's lock
    (probing workers exit when its driver dies); ``clock`` records each stage's time;
    ``dry_run``: nothing is written into the output directory (module docstring)."""
    from mocagen.body.template import load_template

    clock = clock or StageClock()
    out = Path(recipe.output.dir).resolve()
    with clock.stage("template"):
        tpath = _template_path(recipe)
        template = load_template(tpath)
        worker_template(tpath, template.content_hash)
    with ExitStack() as scratch:
        with clock.stage("motions"):
            motions = resolve_motions(recipe, _motion_base(out, dry_run, scratch))
        with clock.stage("identities"):
            identities = resolve_identities(recipe, template, out, write_cache=not dry_run)
        tasks = [ProbeTask(m.path, m.expected_sha256, str(out), tpath, template.content_hash, recipe.sources.joint_map,
                           driver, write_cache=not dry_run) for m in motions]
        workers = effective_workers(recipe.parallel.workers)
        parallel = len(tasks) > 8 and workers > 1
        with clock.stage("probe"):
            probes = list(run_local(probe_motion, tasks, workers, ordered=True) if parallel else run_serial(probe_motion, tasks))
    with clock.stage("plan"):
        plan = make_plan(recipe, out, tpath, template.content_hash, motions, identities, probes)
    if recipe.strict and plan.skipped:
        first = plan.skipped[0]
        raise InputFileError(first["input"], None, None, f"{first['reason']} (strict build)")
    with clock.stage("tolerances"):
        plan.tolerances = plan_tolerances(plan, workers, write_cache=not dry_run)
    return plan


def _motion_base(out: Path, dry_run: bool, scratch: ExitStack) -> Path:
    """Where the built-in clips live (``BASE/inputs/motions``): the output directory, or for a
    dry run whose output holds none yet, a temporary folder removed when ``scratch`` closes."""
    if not dry_run or any((out / "inputs" / "motions").glob("*.bvh")):
        return out
    return Path(scratch.enter_context(tempfile.TemporaryDirectory(prefix="mocagen-dry-run-")))


def shard_tasks(plan: BuildPlan, driver: DriverLink | None = None) -> list[ShardTask]:
    """One ShardTask per planned shard (``driver``: the lock of the build running them)."""
    out = str(Path(plan.recipe.output.dir).resolve())
    seqs = plan.sequences
    tasks = []
    for job in plan.shards:
        clips = tuple(
            ClipInput(c.sequence_index, c.identity_index, seqs[c.sequence_index].id, plan.identity_ids[c.identity_index],
                      seqs[c.sequence_index].cache, plan.betas[c.identity_index], seqs[c.sequence_index].source_fps,
                      None if plan.tolerances is None else plan.tolerances[c.identity_index], job.split)
            for c in job.clips
        )
        tasks.append(ShardTask(out, job.name, job.split, job.index, clips, plan.recipe, plan.recipe_hash,
                               plan.template_path, plan.template_hash, job.num_frames, driver))
    return tasks


def recipe_frames(recipe: Any, n: int) -> tuple[list[tuple[dict[str, np.ndarray], str]], Any]:
    """Render ``n`` frames of a recipe's plan without building (``mocagen preview RECIPE``):
    frames spread over the first clips of each split. Returns (frame dict, caption) pairs
    and the template."""
    from mocagen.render.engines import get_renderer
    from mocagen.render.frames import render_clip
    from mocagen.retarget.cache import load_clip

    plan = prepare_plan(recipe)
    clips = [c for task in shard_tasks(plan) for c in task.clips]
    if not clips:
        raise ValueError("the recipe plans no clips")
    template = worker_template(plan.template_path, plan.template_hash)
    w, h = recipe.render.resolution
    renderer = get_renderer(recipe.render.engine, template, w, h, tuple(recipe.render.channels), recipe.render.platform)
    picked = [clips[i] for i in np.unique(np.linspace(0, len(clips) - 1, min(n, len(clips))).round().astype(int))]
    per_clip = max(1, -(-n // len(picked)))
    out: list[tuple[dict[str, np.ndarray], str]] = []
    for clip in picked:
        state = prepare_recipe_clip(template, recipe, clip, load_clip(clip.cache))
        keep = np.unique(np.linspace(0, len(state.frames) - 1, min(per_clip, len(state.frames))).round().astype(int))
        state.theta, state.trans, state.frames = state.theta[keep], state.trans[keep], state.frames[keep]
        for batch in render_clip(state, renderer, tuple(recipe.render.channels), w):
            for j in range(len(batch["iuv"])):
                fr = {k: v[j] for k, v in batch.items()}
                out.append((fr, f"{clip.sequence_id[:22]} {clip.identity_id[:14]} f{int(fr['frame_index'])}"))
    return out[:n], template


def _check_existing(out: Path, plan: BuildPlan) -> None:
    check_existing_plan(out, plan.plan_hash, plan.hash_parts())


def build(recipe: Recipe, *, dry_run: bool = False, scheduler: str | None = None, workers: int | None = None,
          backend: str | None = None, strict: bool | None = None, progress: bool = True,
          force: bool = False, only: tuple[str, ...] = ()) -> BuildResult:
    """Build (or resume) the dataset of ``recipe``; see the module docstring. One build
    per output directory at a time (BuildLockedError for the second); a full disk is
    one ShardError naming the file. ``only``: shard-name patterns (fnmatch, ``.h5``
    optional): build just those shards of the plan (a slice; no manifest is written)."""
    chosen: Any = backend or ("dask" if scheduler else recipe.parallel.backend)
    par = replace(recipe.parallel, workers=recipe.parallel.workers if workers is None else workers, backend=chosen,
                  scheduler=scheduler or recipe.parallel.scheduler)
    recipe = replace(recipe, parallel=par, strict=recipe.strict if strict is None else strict)
    out = Path(recipe.output.dir).resolve()
    check_output_dir(recipe, out, force, write_test=not dry_run)
    if dry_run:
        return _plan_only(recipe, out)
    if par.scheduler:
        where = f"{recipe.source_path}: parallel.scheduler" + (" (--scheduler)" if scheduler else "")
        check_scheduler(par.scheduler, where=where)  # before planning: an unreachable scheduler fails in seconds
    lock = BuildLock(out)
    try:
        link = lock.acquire()
        return _build_locked(recipe, out, link, progress, only)
    except OSError as exc:
        full = disk_full_error(exc, out)
        if full is None:
            raise
        raise full from exc
    finally:
        lock.release()


def _plan_only(recipe: Recipe, out: Path) -> BuildResult:
    """``--dry-run``: the plan of ``recipe``, with ``out`` only read (module docstring)."""
    BuildLock(out).check_free()
    t0 = time.monotonic()
    clock = StageClock()
    try:
        plan = prepare_plan(recipe, None, clock, dry_run=True)
    except OSError as exc:
        full = disk_full_error(exc, out)
        if full is None:
            raise
        raise full from exc
    stages = clock.seconds | {"driver_max_rss_mb": driver_max_rss_mb()}
    return BuildResult(out, plan, None, list(plan.skipped), time.monotonic() - t0, 0, stages)


def _selected(recipe: Recipe, tasks: list[ShardTask], only: tuple[str, ...]) -> list[ShardTask]:
    if not only:
        return tasks
    pats = [p if p.endswith(".h5") or p.endswith("*") else p + ".h5" for p in only]
    chosen = [t for t in tasks if any(fnmatch.fnmatchcase(t.name, p) for p in pats)]
    if not chosen:
        raise RecipeError(f"{recipe.source_path}: --shards: expected patterns matching planned shards "
                          f"({tasks[0].name if tasks else 'none'} ... {tasks[-1].name if tasks else ''}), "
                          f"found none matching {', '.join(only)}")
    return chosen


def _build_locked(recipe: Recipe, out: Path, link: DriverLink, progress: bool,
                  only: tuple[str, ...] = ()) -> BuildResult:
    par = recipe.parallel
    t0 = time.monotonic()
    clock = StageClock()
    plan = prepare_plan(recipe, link, clock)
    _check_existing(out, plan)
    tasks = _selected(recipe, shard_tasks(plan, link), only)  # a bad --shards before anything is written
    with clock.stage("write_plan"):
        write_plan(plan, out)
        clean_partials(out)
    planned = {t.name: t.planned_frames for t in tasks}
    bar = Progress(sum(planned.values()), len(tasks), out, enabled=progress)
    stop = threading.Event()
    ticker = threading.Thread(target=tick, args=(bar, stop, out / TIMELINE_NAME), daemon=True)
    ticker.start()
    results: dict[str, dict[str, Any]] = {}
    t_render = time.monotonic()
    try:
        with clock.stage("render"):
            for rec in run_tasks(tasks, par.backend, par.workers, par.scheduler):
                results[rec["name"]] = rec
                bar.shard_done(rec, planned[rec["name"]])
    finally:
        stop.set()
        ticker.join(timeout=2)
        bar.finish()
    render_seconds = time.monotonic() - t_render
    doc = None
    if not only or len(results) == len(plan.shards):
        with clock.stage("manifest"):
            doc = manifest_doc(plan, results)
            write_manifest(out, doc)
    rendered = sum(r["num_frames"] for r in results.values() if r["status"] == "written")
    write_build_log(out, recipe, results, time.monotonic() - t0, render_seconds, rendered, clock.seconds)
    skipped = doc["skipped"] if doc else list(plan.skipped)
    return BuildResult(out, plan, doc, skipped, time.monotonic() - t0, rendered, dict(clock.seconds))
