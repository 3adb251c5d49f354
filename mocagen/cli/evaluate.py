"""``mocagen evaluate``: metrics of a checkpoint, of the mean-pose baseline, or of every
step checkpoint of a run (the learning curve); table + JSON (extra ``train``).

    mocagen evaluate RUN/ckpt-last.pt [DATASET] --split test
    mocagen evaluate --baseline mean DATASET [--config CONFIG.yaml] [--set data.input_res=112]
    mocagen evaluate --baseline mean RUN/ [DATASET]          # the run's own data settings
    mocagen evaluate RUN/ --curve [DATASET] [--max-frames 512] [--baseline mean]
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import click

from mocagen.cli.train import _overrides
from mocagen.files import write_atomic


@click.command("evaluate")
@click.argument("target", type=click.Path(exists=True))
@click.argument("dataset", type=click.Path(exists=True, file_okay=False), required=False)
@click.option("--split", default="test", show_default=True)
@click.option("--batch-size", type=int, default=None, help="Default: the training batch size.")
@click.option("--max-frames", type=click.IntRange(min=1), default=None,
              help="Evaluate this many frames spread evenly over the split (default: all).")
@click.option("--baseline", type=click.Choice(["mean"]), default=None,
              help="The mean-pose model (mean rotations, beta 0, true camera) instead of a checkpoint; "
                   "with --curve, drawn as dashed lines.")  # fmt: skip
@click.option("--curve", is_flag=True, help="TARGET is a run directory: evaluate every ckpt-STEP.pt, write "
              "curve-SPLIT.csv/.json/.png and losses.png there.")  # fmt: skip
@click.option("--config", "config_path", type=click.Path(exists=True, dir_okay=False), default=None,
              help="--baseline on a dataset directory: the training config whose data settings to use.")
@click.option("--set", "sets", multiple=True, metavar="KEY=VALUE", help="--baseline: override a config key.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False), default=None,
              help="Write the metrics here (default: metrics-SPLIT.json next to the checkpoint, "
                   "metrics-mean-SPLIT.json in a run directory).")  # fmt: skip
def evaluate(target: str, dataset: str | None, split: str, batch_size: int | None, max_frames: int | None,
             baseline: str | None, curve: bool, config_path: str | None, sets: tuple[str, ...],
             json_path: str | None) -> None:  # fmt: skip
    """MPJPE (all, per joint group), PA-MPJPE, MPVPE (mm), rotation errors (deg), beta errors,
    MSE(theta, beta), part segmentation and foreground scores (docs/training.md, "Evaluation")."""
    from mocagen.train.evaluate import format_table

    path = Path(target)
    if (config_path or sets) and not baseline:
        raise click.UsageError("--config and --set apply to --baseline mean only (a checkpoint carries its config)")
    if curve:
        _curve(path, dataset, split, batch_size, max_frames, baseline is not None, json_path)
        return
    if baseline:
        res = _baseline(path, dataset, split, batch_size, max_frames, config_path, sets)
        name = "mean pose"
        out = Path(json_path) if json_path else (path / f"metrics-mean-{split}.json" if _is_run(path) else None)
    else:
        if path.is_dir():
            raise click.UsageError(f"{path}: is a directory; give a checkpoint file, or --curve to evaluate "
                                   "its ckpt-STEP.pt files, or --baseline mean")  # fmt: skip
        from mocagen.train.evaluate import evaluate as run

        res = run(path, dataset, split, batch_size, max_frames)
        name = path.parent.name or "run"
        out = Path(json_path) if json_path else path.with_name(f"metrics-{split}.json")
    click.echo(format_table({name: res}))
    if out is not None:
        write_atomic(out, json.dumps(res, indent=1))
        click.echo(f"metrics: {out}")


def _is_run(path: Path) -> bool:
    return path.is_dir() and (path / "config.json").is_file()


def _baseline(path: Path, dataset: str | None, split: str, batch_size: int | None, max_frames: int | None,
              config_path: str | None, sets: tuple[str, ...]) -> dict[str, Any]:  # fmt: skip
    from mocagen.train.config import load_config
    from mocagen.train.evaluate import config_from_json, evaluate_mean

    overrides = _overrides(sets)
    if batch_size is not None:
        overrides["data.batch_size"] = batch_size
    if _is_run(path):
        if config_path:
            raise click.UsageError(f"{path}: a run directory carries its config.json; --config applies to a dataset")
        if dataset is not None:
            overrides["data.dataset"] = dataset
        cfg = config_from_json((path / "config.json").read_text(), overrides, str(path / "config.json"))
    elif path.is_dir() and (path / "manifest.json").is_file():
        if dataset is not None:
            raise click.UsageError(f"{path}: a dataset; the second DATASET argument applies to a run directory")
        overrides["data.dataset"] = str(path)
        cfg = load_config(config_path, overrides)
    else:
        raise click.UsageError(f"{path}: --baseline mean expects a dataset directory (manifest.json) or a run "
                               "directory (config.json)")  # fmt: skip
    return evaluate_mean(cfg, split, max_frames)


def _curve(path: Path, dataset: str | None, split: str, batch_size: int | None, max_frames: int | None,
           baseline: bool, json_path: str | None) -> None:  # fmt: skip
    from mocagen.train.curves import evaluate_curve
    from mocagen.train.evaluate import format_table

    if not path.is_dir():
        raise click.UsageError(f"{path}: --curve expects a run directory (the ckpt-STEP.pt files' folder)")
    if json_path:
        raise click.UsageError("--json: --curve writes curve-SPLIT.json in the run directory")
    res = evaluate_curve(path, dataset, split, batch_size, max_frames, baseline,
                         progress=lambda s: click.echo(f"== step {s}", err=True))  # fmt: skip
    table = {f"step {r['step']}": r for r in res["rows"]}
    if res["baseline"] is not None:
        table = {"mean pose": res["baseline"], **table}
    click.echo(format_table(table))
    for f in res["files"]:
        click.echo(f"wrote: {f}")
