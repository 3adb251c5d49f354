"""``manifest.json``: the dataset's table of contents (deterministic: the same recipe and
inputs give a byte-identical manifest), and ``build_log.json`` (timings, workers,
memory: everything that may differ between runs).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from mocagen.files import write_atomic
from mocagen.pipeline.plan import Plan
from mocagen.recipe.load import recipe_to_dict
from mocagen.shards.schema import DATASET_FORMAT, MANIFEST_NAME, SCHEMA_VERSION, SPLITS

_SHARD_KEYS = ("name", "split", "sha256", "meta_sha256", "bytes", "num_frames", "num_clips", "sequences", "identities")


def manifest_doc(plan: Plan, results: dict[str, dict[str, Any]]) -> dict[str, Any]:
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
