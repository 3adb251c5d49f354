"""The build pipeline: recipe -> inputs -> plan -> shard jobs -> workers -> manifest.

Only this package knows the stage order. ``build(recipe)`` is what ``mocagen build
RECIPE`` runs; ``prepare_plan`` stops after planning (``--dry-run``), ``recipe_frames``
renders a few frames of the plan without building (``mocagen preview RECIPE``).

Modules, in the order a build uses them:

* ``stages``: the stage order (``build``, ``prepare_plan``, ``shard_tasks``, ``recipe_frames``);
* ``outdir``: what an output directory may hold, and whether a build may write it;
* ``lock``: one build per output directory, workers that die with their driver;
* ``inputs``: motion files, identity bank and template of a recipe;
* ``probe``: sha256 and frame count of each motion, retargeted once into the clip cache;
* ``plan``: split, clips and shard jobs, written to ``OUT/plan/``;
* ``tolerances``: joint depth tolerances of the planned identities, cached;
* ``executors``: serial, joblib or Dask runs of the jobs;
* ``shard_job``: one shard rendered and published by a worker (``worker``: its process state);
* ``progress``: frames done per job, the progress line and ``build_timeline.csv``;
* ``disk_full``: a full disk as one error line;
* ``manifest``: ``manifest.json`` and ``build_log.json``.
"""

from __future__ import annotations

from mocagen.pipeline.progress import TIMELINE_NAME
from mocagen.pipeline.stages import BuildResult, build, prepare_plan, recipe_frames, shard_tasks

__all__ = ["TIMELINE_NAME", "BuildResult", "build", "prepare_plan", "recipe_frames", "shard_tasks"]
