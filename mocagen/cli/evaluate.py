"""``mocagen evaluate CKPT DATASET --split test``: metrics table + JSON (extra ``train``)."""

from __future__ import annotations

import json
from pathlib import Path

import click


@click.command("evaluate")
@click.argument("ckpt", type=click.Path(exists=True, dir_okay=False))
@click.argument("dataset", type=click.Path(exists=True, file_okay=False), required=False)
@click.option("--split", default="test", show_default=True)
@click.option("--batch-size", type=int, default=None, help="Default: the training batch size.")
@click.option("--max-frames", type=int, default=None, help="Stop after this many frames.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False), default=None,
              help="Write the metrics here (default: metrics-SPLIT.json next to the checkpoint).")
def evaluate(ckpt: str, dataset: str | None, split: str, batch_size: int | None, max_frames: int | None,
             json_path: str | None) -> None:  # fmt: skip
    """MPJPE, PA-MPJPE, MPVPE (mm), MSE(theta, beta), part segmentation and foreground scores."""
    from mocagen.train.evaluate import evaluate as run
    from mocagen.train.evaluate import format_table

    res = run(ckpt, dataset, split, batch_size, max_frames)
    click.echo(format_table({Path(ckpt).parent.name or "run": res}))
    out = Path(json_path) if json_path else Path(ckpt).with_name(f"metrics-{split}.json")
    out.write_text(json.dumps(res, indent=1))
    click.echo(f"metrics: {out}")
