"""``mocagen bench build [--json]``: end-to-end build speed and size.

Builds the built-in synthesized motions with random shapes into a temporary
directory, through the real pipeline (probe, plan, FK + skinning, GL raster,
ground truth, Zstd shards), after a warm-up build so worker start-up (process
spawn, template load, GL context) is not counted. Configurations:

* ``2w-224``: 2 workers, 224x224, IUV only (target >= 450 frames/s, <= 15 KB a frame);
* ``1w-224`` and ``1w-512``: one worker at 224 and 512 px;
* ``channels-224``: IUV + depth + face_id/barycentric, for bytes a frame per channel;
* ``tight-224``: the person's longer side at 187 of 224 px (HMR / SPIN crop, 1.2 x box).
"""

from __future__ import annotations

import json
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import click

TARGET_FPS = 450.0
TARGET_BYTES = 15_000

CONFIGS: dict[str, dict[str, Any]] = {
    "2w-224": {"workers": 2, "size": 224, "channels": ["iuv"], "shapes": 3},
    "1w-224": {"workers": 1, "size": 224, "channels": ["iuv"], "shapes": 1},
    "1w-512": {"workers": 1, "size": 512, "channels": ["iuv"], "shapes": 1},
    "channels-224": {"workers": 1, "size": 224, "channels": ["iuv", "depth", "face_id"], "shapes": 1, "max_frames": 40},
    # HMR / SPIN crops: box side = 1.2 x the person's longer side -> 187 of 224 px.
    "tight-224": {"workers": 2, "size": 224, "channels": ["iuv"], "shapes": 1, "person_px": 187},
}


def _recipe(tmp: Path, name: str, cfg: dict[str, Any], template: str | None, motions: Path) -> Any:
    from mocagen.recipe import recipe_from_dict

    raw = {
        "name": f"bench-{name}", "seed": 1,
        "sources": {"motions": str(motions / "*.bvh"), "identities": {"random": 2 * cfg["shapes"] + 4, "seed": 1},
                    **({"template": template} if template else {})},
        "sampling": {"shapes_per_sequence": cfg["shapes"], "max_frames": cfg.get("max_frames"),
                     **({"camera": {"person_px": cfg["person_px"]}} if "person_px" in cfg else {})},
        "split": {"train_fraction": 0.5, "train_identities": cfg["shapes"] + 2},
        "render": {"resolution": [cfg["size"], cfg["size"]], "channels": cfg["channels"]},
        "output": {"dir": str(tmp / name), "shard_size_mb": 4.0},
        "parallel": {"workers": cfg["workers"], "backend": "local"},
    }  # fmt: skip
    return recipe_from_dict(raw, f"<bench {name}>")


def _foreground(out: Path, n: int = 32) -> float:
    from mocagen.shards.reader import open_dataset

    ds = open_dataset(out)
    sp = ds[ds.splits[0]]
    idx = [int(i) for i in range(0, len(sp), max(1, len(sp) // n))][:n]
    fg = [float((sp.read(i, ["iuv"])["iuv"][..., 0] > 0).mean()) for i in idx]
    ds.close()
    return sum(fg) / len(fg)


def run_config(name: str, tmp: Path, template: str | None, motions: Path, repeat: int = 1,
               workers: int | None = None) -> dict[str, Any]:  # fmt: skip
    import os
    import statistics
    from dataclasses import replace

    from mocagen.pipeline import build
    from mocagen.report.summary import dataset_summary

    cfg = {**CONFIGS[name], **({"workers": workers or os.cpu_count() or 1} if workers is not None else {})}
    recipe = _recipe(tmp, name, cfg, template, motions)
    load_before = os.getloadavg()[0]
    # Warm-up: a short build with the same workers starts them, loads the template, makes GL contexts.
    warm = replace(recipe, output=replace(recipe.output, dir=str(tmp / f"{name}-warm")),
                   sampling=replace(recipe.sampling, max_frames=4))
    build(warm, progress=False)
    runs: list[float] = []
    for k in range(max(1, repeat)):
        if k:  # a fresh build each time (a rerun would reuse the finished shards)
            shutil.rmtree(recipe.output.dir)
        t0 = time.monotonic()
        res = build(recipe, progress=False)
        wall = time.monotonic() - t0
        log = json.loads((res.out_dir / "build_log.json").read_text())
        runs.append(log["frames_per_s"])
    s = dataset_summary(res.out_dir)
    return {
        "config": name, "workers": cfg["workers"], "resolution": cfg["size"], "channels": cfg["channels"],
        "frames": s["frames"], "render_seconds": log["render_seconds"], "frames_per_s": round(statistics.median(runs), 1),
        "frames_per_s_runs": runs, "wall_seconds_with_plan": round(wall, 2), "bytes_per_frame": round(s["bytes_per_frame"]),
        "bytes_per_frame_by_field": {k: round(v) for k, v in s["bytes_per_frame_by_field"].items()},
        "foreground_fraction": round(_foreground(res.out_dir), 3),
        "max_rss_mb_per_worker": log["max_rss_mb_per_worker"], "cpus": os.cpu_count(),
        "load_average_1min": [round(load_before, 2), round(os.getloadavg()[0], 2)],
    }  # fmt: skip


@click.command("build")
@click.option("--json", "as_json", is_flag=True, help="Print results as JSON.")
@click.option("--config", "configs", multiple=True, type=click.Choice(sorted(CONFIGS)), help="Only these configurations.")
@click.option("--template", default=None, help="Template file (default: the cached one).")
@click.option("--keep", default=None, type=click.Path(file_okay=False), help="Keep the bench datasets in this directory.")
@click.option("--repeat", default=1, show_default=True, type=click.IntRange(1, 20),
              help="Measured builds per configuration; frames/s is their median (all runs are in the JSON).")
@click.option("--workers", default=None, type=click.IntRange(0), help="Workers of every configuration (0: one per CPU).")
def bench(as_json: bool = False, configs: tuple[str, ...] = (), template: str | None = None, keep: str | None = None,
          repeat: int = 1, workers: int | None = None) -> None:  # fmt: skip
    """End-to-end build speed (frames/s) and size (bytes a frame)."""
    from mocagen.motion.synth import write_synth_clips
    from mocagen.report.jsonout import JsonOutput

    tmp = Path(keep) if keep else Path(tempfile.mkdtemp(prefix="mocagen-bench-build-"))
    tmp.mkdir(parents=True, exist_ok=True)
    motions = tmp / "motions"
    motions.mkdir(exist_ok=True)
    write_synth_clips(motions)
    try:
        with JsonOutput(as_json):  # library prints go to stderr
            results = [run_config(name, tmp, template, motions, repeat, workers) for name in (configs or CONFIGS)]
    finally:
        if not keep:
            shutil.rmtree(tmp, ignore_errors=True)
    if as_json:
        click.echo(json.dumps({"target_fps_2w_224": TARGET_FPS, "target_bytes_per_frame": TARGET_BYTES, "results": results}, indent=1))
        return
    for r in results:
        fields = ", ".join(f"{k} {v / 1e3:.2f}" for k, v in r["bytes_per_frame_by_field"].items() if v >= 50)
        spread = f" (runs {min(r['frames_per_s_runs']):.0f}-{max(r['frames_per_s_runs']):.0f})" if len(r["frames_per_s_runs"]) > 1 else ""
        click.echo(f"{r['config']:>13}: {r['frames']} frames, {r['frames_per_s']:.0f} frames/s{spread} "
                   f"(load {r['load_average_1min'][0]:.1f} on {r['cpus']} CPUs), "
                   f"{r['bytes_per_frame'] / 1e3:.2f} KB a frame (fg {r['foreground_fraction']:.0%}); KB by field: {fields}")
    main = next((r for r in results if r["config"] == "2w-224"), None)
    if main:
        click.echo(f"target 2w-224: >= {TARGET_FPS:.0f} frames/s (got {main['frames_per_s']:.0f}), "
                   f"<= {TARGET_BYTES / 1e3:.0f} KB a frame (got {main['bytes_per_frame'] / 1e3:.2f})")
