"""``manifest.json``: the dataset's table of contents (deterministic: the same recipe and
inputs give a byte-identical manifest), and ``build_log.json`` (timings, workers,
memory: everything that may differ between runs).
"""

from __future__ import annotations

import json
import resource
import socket
from pathlib import Path
from typing import Any

from mocagen.files import write_atomic
from mocagen.pipeline.plan import BuildPlan
from mocagen.recipe.load import recipe_to_dict
from mocagen.recipe.schema import Recipe
from mocagen.shards.schema import DATASET_FORMAT, MANIFEST_NAME, SCHEMA_VERSION, SPLITS

_SHARD_KEYS = ("name", "split", "sha256", "meta_sha256", "bytes", "num_frames", "num_clips", "sequences", "identities")


def manifest_doc(plan: BuildPlan, results: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The manifest of a finished build; ``results`` maps shard name -> job record."""
    from mocagen import __version__

    shards: list[dict[str, Any]] = []
    skipped = list(plan.skipped)
    for job in plan.shards:
        rec = results[job.name]
        shards.append({k: rec[k] for k in _SHARD_KEYS if k in rec} | {"split": job.split})
        skipped += [dict(s, shard=job.name) for s in rec.get("skipped", [])]
    splits = {}
    for split in SPLITS:
        mine = [s for s in shards if s["split"] == split]
        splits[split] = {
            "frames": sum(s["num_frames"] for s in mine),
            "clips": sum(s["num_clips"] for s in mine),
            "shards": len(mine),
            "sequences": sorted({q for s in mine for q in s["sequences"]}),
            "identities": sorted({i for s in mine for i in s["identities"]}),
            "bytes": sum(s["bytes"] for s in mine),
        }
    r = plan.recipe
    return {
        "format": DATASET_FORMAT,
        "schema_version": SCHEMA_VERSION,
        "mocagen_version": __version__,
        "name": r.name,
        "recipe_hash": plan.recipe_hash,
        "plan_hash": plan.plan_hash,
        "template_hash": plan.template_hash,
        "resolution": list(r.render.resolution),
        "channels": list(r.render.channels),
        "compression": recipe_to_dict(r.output.compression),
        "frames": sum(s["num_frames"] for s in shards),
        "bytes": sum(s["bytes"] for s in shards),
        "splits": splits,
        "sequences": [{"index": q.index, "id": q.id, "joint_map": q.joint_map} for q in plan.sequences],
        "shards": shards,
        "skipped": skipped,
    }


def write_manifest(out_dir: Path, doc: dict[str, Any]) -> Path:
    path = out_dir / MANIFEST_NAME
    return write_atomic(path, json.dumps(doc, indent=1, sort_keys=True) + "\n")


def driver_max_rss_mb() -> float:
    """Peak resident memory of this (driver) process so far, MB."""
    return round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1)


def write_build_log(out: Path, recipe: Recipe, results: dict[str, dict[str, Any]], seconds: float,
                     render_seconds: float, rendered: int, stages: dict[str, float]) -> None:
    per_pid: dict[str, float] = {}
    for r in results.values():
        per_pid[str(r.get("pid"))] = max(per_pid.get(str(r.get("pid")), 0.0), float(r.get("max_rss_mb", 0.0)))
    doc = {
        "host": socket.gethostname(), "backend": recipe.parallel.backend, "workers": recipe.parallel.workers,
        "scheduler": recipe.parallel.scheduler, "seconds": round(seconds, 2), "render_seconds": round(render_seconds, 2),
        "frames_rendered": rendered, "frames_per_s": round(rendered / max(render_seconds, 1e-9), 1),
        "shards_written": sum(1 for r in results.values() if r["status"] == "written"),
        "shards_reused": sum(1 for r in results.values() if r["status"] == "reused"),
        "max_rss_mb_per_worker": per_pid,
        "driver_max_rss_mb": driver_max_rss_mb(),
        "stages": stages,  # wall seconds: template motions identities probe plan tolerances write_plan render manifest
        "shard_seconds": {name: round(float(r.get("seconds", 0.0)), 2) for name, r in sorted(results.items())},
        # GL contexts that rendered this run's shards (shard attributes gl_vendor/renderer/version)
        "gl": [json.loads(g) for g in sorted({json.dumps(r["gl"], sort_keys=True) for r in results.values() if "gl" in r})],
    }
    write_atomic(out / "build_log.json", json.dumps(doc, indent=1, sort_keys=True) + "\n")
