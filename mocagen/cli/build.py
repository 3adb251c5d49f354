"""``mocagen build RECIPE``: build (or resume) a dataset.

Exit status: 0 everything built; 3 built, but some inputs were skipped (listed in
manifest.json); 2 bad recipe or input (``--strict``), or an output.dir holding other
files (without ``--force``); 1 other errors (another build holds output.dir, disk
full, dask scheduler unreachable or lost, ...).
"""

from __future__ import annotations

import click

from mocagen.files import json_loads

EXIT_SKIPPED = 3


def skip_line(s: dict) -> str:
    """One stderr line for a skipped input, naming its file once: a reader's reason already
    starts with the file."""
    inp, why = str(s.get("input")), str(s.get("reason"))
    return f"skipped: {why}" if why.startswith(inp) else f"skipped: {inp}: {why}"


def _print_plan(summary: dict, out_dir: str) -> None:
    click.echo(f"plan for {out_dir}  (plan {summary['plan_hash'][:12]}, recipe {summary['recipe_hash'][:12]})")
    click.echo(f"  identities: {summary['identity_source']}")
    click.echo(f"  {'split':<6} {'sequences':>9} {'groups':>7} {'identities':>10} {'clips':>7} {'frames':>10} {'shards':>6}"
               f"   (group_by: {summary.get('group_by', 'none')})")  # fmt: skip
    for split, s in summary["splits"].items():
        click.echo(f"  {split:<6} {s['sequences']:>9} {s.get('groups', s['sequences']):>7} {s['identities']:>10} "
                   f"{s['clips']:>7} {s['frames']:>10} {s['shards']:>6}")  # fmt: skip
    gb = summary["est_bytes"] / 1e9
    click.echo(f"  frames {summary['frames']}, estimated {summary['est_bytes_per_frame'] / 1e3:.1f} KB a frame, "
               f"{gb:.3f} GB, ~{summary['est_seconds'] / 60:.1f} min at the planning rate; skipped inputs: {summary['skipped']}")


def _check_workers(recipe_path: str, workers: int | None) -> None:
    """``--workers`` obeys the bound of the recipe key it overrides (parallel.workers)."""
    from mocagen.errors import RecipeError
    from mocagen.recipe.schema import LIMITS

    bound = LIMITS["parallel.workers"]
    if workers is not None and not bound.holds(workers):
        raise RecipeError(f"{recipe_path}: --workers: expected an int {bound.describe(True)} "
                          f"(parallel.workers; 0 = one per CPU), found {workers}")


def _build_log(out_dir: object) -> dict:
    from pathlib import Path

    try:
        return dict(json_loads((Path(str(out_dir)) / "build_log.json").read_text()))
    except (OSError, ValueError):
        return {}


@click.command("build")
@click.argument("recipe_path", metavar="RECIPE", type=click.Path(dir_okay=False))
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help="Override a recipe key (YAML value), repeatable.")
@click.option("--dry-run", is_flag=True, help="Print the plan (counts, size, time) without rendering.")
@click.option("--strict", is_flag=True, default=None, help="A bad input aborts the build (default: recorded and skipped).")
@click.option("--workers", type=int, default=None, help="Worker processes (overrides parallel.workers; 0 = one per CPU).")
@click.option("--backend", type=click.Choice(["local", "dask", "serial"]), default=None, help="Overrides parallel.backend.")
@click.option("--scheduler", default=None, metavar="tcp://HOST:PORT", help="Run shard jobs on this dask.distributed scheduler.")
@click.option("--force", is_flag=True, help="Build into an output.dir that holds files of no mocagen build.")
@click.option("--shards", "only", multiple=True, metavar="PATTERN",
              help="Build only the planned shards matching PATTERN (fnmatch, e.g. 'train-0000[0-4]'), repeatable: "
                   "a slice of the dataset, no manifest. A later run without --shards reuses them.")
@click.option("--no-progress", is_flag=True, help="No progress line.")
@click.option("--json", "as_json", is_flag=True, help="Print the plan summary / manifest totals as JSON.")
def build(recipe_path: str, overrides: tuple[str, ...], dry_run: bool, strict: bool | None, workers: int | None,
          backend: str | None, scheduler: str | None, force: bool, only: tuple[str, ...], no_progress: bool,
          as_json: bool) -> None:
    """Build the dataset of RECIPE into its output.dir; rerun the same command to resume."""
    from mocagen.pipeline import build as run_build
    from mocagen.recipe import load_recipe
    from mocagen.report.jsonout import JsonOutput

    _check_workers(recipe_path, workers)
    with JsonOutput(as_json) as out:
        recipe = load_recipe(recipe_path, overrides)
        res = run_build(recipe, dry_run=dry_run, scheduler=scheduler, workers=workers, backend=backend,
                        strict=strict, progress=not no_progress, force=force, only=only)
        m = res.manifest or {}
        if as_json:
            out.emit(res.summary | {"stages": res.stages} if dry_run else
                     {"out_dir": str(res.out_dir), "frames": m.get("frames"), "bytes": m.get("bytes"),
                      "skipped": len(res.skipped), "seconds": round(res.seconds, 2),
                      "frames_rendered": res.frames_rendered, "stages": res.stages}, indent=1)  # fmt: skip
    if dry_run:
        if not as_json:
            _print_plan(res.summary, str(res.out_dir))
            click.echo("  stages: " + ", ".join(f"{k} {v:.1f} s" for k, v in res.stages.items() if k != "driver_max_rss_mb")
                       + f"; driver peak memory {res.stages.get('driver_max_rss_mb', 0):.0f} MB")
        return
    if not as_json and res.manifest is None:
        click.echo(f"built a slice of {res.out_dir}: rendered {res.frames_rendered} frames in {res.seconds:.1f} s "
                   f"(--shards {' '.join(only)}); no manifest until every shard is built: rerun without --shards")
    elif not as_json:
        log = _build_log(res.out_dir)
        click.echo(f"built {res.out_dir}: {m.get('frames')} frames in {len(m.get('shards', []))} shards, "
                   f"{m.get('bytes', 0) / 1e6:.1f} MB; rendered {res.frames_rendered} frames in {res.seconds:.1f} s "
                   f"({log.get('frames_per_s', 0):.0f} frames/s while rendering); "
                   f"worker memory up to {max(log.get('max_rss_mb_per_worker', {}).values(), default=0):.0f} MB")
        for s in res.skipped:
            click.echo(skip_line(s), err=True)
    if res.skipped:
        raise click.exceptions.Exit(EXIT_SKIPPED)
