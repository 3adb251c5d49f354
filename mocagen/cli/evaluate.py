"""``mocagen evaluate``: metrics of a checkpoint, of the mean-pose baseline, or of every
step checkpoint of a run (the learning curve); table + JSON (extra ``train``).

    mocagen evaluate RUN/ckpt-last.pt [DATASET] --split test [--per-joint]
    mocagen evaluate --baseline mean DATASET [--config CONFIG.yaml] [--set data.input_res=112]
    mocagen evaluate --baseline mean RUN/ [DATASET]          # the run's own data settings
    mocagen evaluate RUN/ --curve [DATASET] [--max-frames 512] [--baseline mean]
    mocagen evaluate RUN/ckpt-last.pt --corrupt densepose [--corrupt-seed 0]
    mocagen evaluate --corruption-stats DATASET --real demo_im_IUV.png [--set augment.densepose_params.KEY=V]
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import click

from mocagen.cli.params import InputFile
from mocagen.cli.train import _overrides
from mocagen.files import write_atomic


@click.command("evaluate")
@click.argument("target", type=InputFile(dir_okay=True))
@click.argument("dataset", type=click.Path(exists=True, file_okay=False), required=False)
@click.option("--split", default="test", show_default=True)
@click.option("--batch-size", type=click.IntRange(min=1), default=None, help="Default: the training batch size.")
@click.option("--max-frames", type=click.IntRange(min=1), default=None,
              help="Evaluate this many frames spread evenly over the split (default: all).")
@click.option("--baseline", type=click.Choice(["mean"]), default=None,
              help="The mean-pose model (mean rotations, beta 0, true camera) instead of a checkpoint; "
                   "with --curve, drawn as dashed lines.")  # fmt: skip
@click.option("--curve", is_flag=True, help="TARGET is a run directory: evaluate every ckpt-STEP.pt, write "
              "curve-SPLIT.csv/.json/.png and losses.png there.")  # fmt: skip
@click.option("--config", "config_path", type=InputFile(), default=None,
              help="--baseline on a dataset directory: the training config whose data settings to use.")
@click.option("--set", "sets", multiple=True, metavar="KEY=VALUE", help="--baseline: override a config key.")
@click.option("--corrupt", type=click.Choice(["densepose"]), default=None,
              help="A checkpoint on test frames corrupted like DensePose output (docs/predict.md); "
                   "default JSON metrics-SPLIT-densepose.json.")  # fmt: skip
@click.option("--corrupt-seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="--corrupt, --corruption-stats: seed of the corruption (with the frame index).")
@click.option("--corruption-stats", is_flag=True, help="TARGET is a dataset: statistics of real DensePose "
              "output (--real), of the split's frames and of the same frames corrupted (docs/predict.md).")  # fmt: skip
@click.option("--real", "real_path", type=InputFile(), default=None,
              help="--corruption-stats: a DensePose IUV PNG (its *_INDS.png beside it separates people).")
@click.option("--min-pixels", type=click.IntRange(min=1), default=2000, show_default=True,
              help="--corruption-stats: people of the real PNG with at least this many pixels.")
@click.option("--flip-test/--no-flip-test", default=None,
              help="Average each prediction with the mirrored prediction on the mirrored frame "
                   "(default: the checkpoint's model.flip_test).")  # fmt: skip
@click.option("--pose-reader", type=click.Choice(["regressor", "stats", "mean"]), default=None,
              help="Where a checkpoint's joint rotations come from (default: its model.pose_reader; stats "
                   "and mean need one trained with the second reader); default JSON "
                   "metrics-SPLIT-READER.json.")  # fmt: skip
@click.option("--per-joint", is_flag=True, help="Also print the body-23 rotation error of each joint "
              "(the JSON always has it: body23_rot_deg_by_joint).")  # fmt: skip
@click.option("--json", "json_path", type=click.Path(dir_okay=False), default=None,
              help="Write the metrics here (default: metrics-SPLIT.json next to the checkpoint, "
                   "metrics-mean-SPLIT.json in a run directory; metrics-SPLIT-on-NAME-HASH.json for "
                   "a DATASET other than the run's own).")  # fmt: skip
def evaluate(target: str, dataset: str | None, split: str, batch_size: int | None, max_frames: int | None,
             baseline: str | None, curve: bool, config_path: str | None, sets: tuple[str, ...], corrupt: str | None,
             corrupt_seed: int, corruption_stats: bool, real_path: str | None, min_pixels: int,
             flip_test: bool | None, pose_reader: str | None, per_joint: bool, json_path: str | None) -> None:  # fmt: skip
    """MPJPE (all, per joint group), PA-MPJPE, MPVPE (mm), rotation errors (deg), beta errors,
    MSE(theta, beta), part segmentation and foreground scores (docs/training.md, "Evaluation")."""
    from mocagen.train.evaluate import dataset_tag, format_table

    path = Path(target)
    if corruption_stats:
        _corruption_stats(path, real_path, split, max_frames, corrupt_seed, min_pixels, sets, json_path)
        return
    if (config_path or sets) and not baseline:
        raise click.UsageError("--config and --set apply to --baseline mean only (a checkpoint carries its config)")
    if corrupt and (baseline or curve):
        raise click.UsageError("--corrupt applies to one checkpoint, not to --curve or --baseline "
                               "(the mean pose does not read the frames)")  # fmt: skip
    if flip_test is not None and baseline and not curve:
        raise click.UsageError("--flip-test applies to a checkpoint (the mean pose does not read the frames)")
    if pose_reader and (baseline or curve):
        raise click.UsageError("--pose-reader applies to one checkpoint, not to --curve or --baseline")
    if curve:
        if per_joint:
            raise click.UsageError("--per-joint applies to one checkpoint or --baseline mean; --curve writes "
                                   "every joint to curve-SPLIT.json")  # fmt: skip
        _curve(path, dataset, split, batch_size, max_frames, baseline is not None, json_path, flip_test)
        return
    if baseline:
        res = _baseline(path, dataset, split, batch_size, max_frames, config_path, sets)
        name = "mean pose"
        tag = dataset_tag(dataset, res.get("trained_on")) if _is_run(path) else ""
        out = Path(json_path) if json_path else (path / f"metrics-mean-{split}{tag}.json" if _is_run(path) else None)
    else:
        if path.is_dir():
            raise click.UsageError(f"{path}: is a directory; give a checkpoint file, or --curve to evaluate "
                                   "its ckpt-STEP.pt files, or --baseline mean")  # fmt: skip
        from mocagen.train.evaluate import evaluate as run

        res = run(path, dataset, split, batch_size, max_frames, corrupt, corrupt_seed, flip_test, pose_reader)
        name = path.parent.name or "run"
        if res["flip_test"]:
            click.echo("flip test: each prediction averaged with the mirrored one on the mirrored frame")
        suffix = (dataset_tag(dataset, res.get("trained_on")) + (f"-{corrupt}" if corrupt else "")
                  + (f"-{pose_reader}" if pose_reader else ""))  # fmt: skip
        out = Path(json_path) if json_path else path.with_name(f"metrics-{split}{suffix}.json")
        if corrupt:
            name = f"{name} ({corrupt}-corrupted)"
            click.echo(f"frames: {res['frames']} of split {split}, corrupted by the {corrupt} model, seed {corrupt_seed}")
    click.echo(format_table({name: res}, per_joint=per_joint))
    if out is not None:
        write_atomic(out, json.dumps(res, indent=1))
        click.echo(f"metrics: {out}")


def _is_run(path: Path) -> bool:
    return path.is_dir() and (path / "config.json").is_file()


def _baseline(path: Path, dataset: str | None, split: str, batch_size: int | None, max_frames: int | None,
              config_path: str | None, sets: tuple[str, ...]) -> dict[str, Any]:  # fmt: skip
    from mocagen.train.config import load_config
    from mocagen.train.evaluate import config_from_json, evaluate_mean, trained_dataset

    overrides = _overrides(sets, str(path))
    trained_on = None
    if batch_size is not None:
        overrides["data.batch_size"] = batch_size
    if _is_run(path):
        if config_path:
            raise click.UsageError(f"{path}: a run directory carries its config.json; --config applies to a dataset")
        if dataset is not None:
            overrides["data.dataset"] = dataset
        text = (path / "config.json").read_text(errors="replace")
        trained_on = trained_dataset(text, str(path / "config.json"))
        cfg = config_from_json(text, overrides, str(path / "config.json"))
    elif path.is_dir() and (path / "manifest.json").is_file():
        if dataset is not None:
            raise click.UsageError(f"{path}: a dataset; the second DATASET argument applies to a run directory")
        overrides["data.dataset"] = str(path)
        cfg = load_config(config_path, overrides)
    else:
        raise click.UsageError(f"{path}: --baseline mean expects a dataset directory (manifest.json) or a run "
                               "directory (config.json)")  # fmt: skip
    res = evaluate_mean(cfg, split, max_frames)
    res.update(dataset=str(cfg.data.dataset), trained_on=trained_on)
    return res


def _curve(path: Path, dataset: str | None, split: str, batch_size: int | None, max_frames: int | None,
           baseline: bool, json_path: str | None, flip_test: bool | None) -> None:  # fmt: skip
    from mocagen.train.curves import evaluate_curve
    from mocagen.train.evaluate import format_table

    if not path.is_dir():
        raise click.UsageError(f"{path}: --curve expects a run directory (the ckpt-STEP.pt files' folder)")
    if json_path:
        raise click.UsageError("--json: --curve writes curve-SPLIT.json in the run directory")
    res = evaluate_curve(path, dataset, split, batch_size, max_frames, baseline,
                         progress=lambda s: click.echo(f"== step {s}", err=True), flip_test=flip_test)  # fmt: skip
    table = {f"step {r['step']}": r for r in res["rows"]}
    if res["baseline"] is not None:
        table = {"mean pose": res["baseline"], **table}
    click.echo(format_table(table))
    for f in res["files"]:
        click.echo(f"wrote: {f}")


def _corruption_stats(path: Path, real_path: str | None, split: str, max_frames: int | None, seed: int,
                      min_pixels: int, sets: tuple[str, ...], json_path: str | None) -> None:  # fmt: skip
    """The calibration table of the DensePose-like corruption (docs/predict.md)."""
    import numpy as np

    from mocagen.qa import iuv_stats
    from mocagen.sampling.camera import person_px_default
    from mocagen.shards.reader import open_dataset
    from mocagen.train.config import load_config
    from mocagen.train.corrupt import corrupt_iuv
    from mocagen.train.densepose_io import crop_person, read_iuv_people, select_people
    from mocagen.train.evaluate import sample_indices

    if real_path is None:
        raise click.UsageError("--corruption-stats needs --real PNG (a DensePose IUV image)")
    overrides = _overrides(sets, str(path))
    bad = [k for k in overrides if not k.startswith("augment.densepose_params.")]
    if bad:
        raise click.UsageError(f"--corruption-stats: --set takes augment.densepose_params.KEY=VALUE, found {bad[0]!r}")
    params = load_config(None, overrides).augment.densepose_params
    frames = open_dataset(path)[split]
    size = int(frames.image_size[1])
    person_px = float(np.mean(person_px_default(size)))
    people = select_people(read_iuv_people(real_path, merge=False), min_pixels=min_pixels)  # instances as written
    if not people:
        raise click.UsageError(f"{real_path}: no person with at least {min_pixels} pixels (--min-pixels)")
    real = [crop_person(q.iuv, size, person_px)[0] for q in people]
    idx = sample_indices(len(frames), 256 if max_frames is None else max_frames)
    clean = [frames.read(int(i), ["iuv"])["iuv"] for i in idx]
    corrupted = [corrupt_iuv(f, np.random.default_rng([seed, int(i)]), params) for f, i in zip(clean, idx, strict=True)]
    sets_ = {"real": iuv_stats.measure_set(real), "clean": iuv_stats.measure_set(clean),
             "corrupted": iuv_stats.measure_set(corrupted)}  # fmt: skip
    table = iuv_stats.compare(sets_)
    click.echo(f"real: {len(real)} people of {real_path} (>= {min_pixels} px) cropped to {size} px, person "
               f"{person_px:.0f} px; clean, corrupted: {len(idx)} frames of {path} split {split}, seed {seed}")  # fmt: skip
    click.echo(iuv_stats.format_table(table))
    areas = {n: dict(zip(iuv_stats.AREA_GROUPS, (round(float(v), 4) for v in s["area_share"]), strict=True))
             for n, s in sets_.items()}  # fmt: skip
    click.echo("area shares: " + "; ".join(f"{n} " + ", ".join(f"{g} {v:.3f}" for g, v in a.items()) for n, a in areas.items()))
    if json_path:
        doc = {"real": str(real_path), "people": len(real), "dataset": str(path), "split": split,
               "frames": idx.tolist(), "seed": seed, "size": size, "person_px": person_px,
               "params": dataclasses.asdict(params), "table": table, "area_share": areas}  # fmt: skip
        write_atomic(Path(json_path), json.dumps(doc, indent=1))
        click.echo(f"statistics: {json_path}")
