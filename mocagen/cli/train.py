"""``mocagen train CONFIG.yaml``: train the DenseRaC model on shards (extra ``train``)."""

from __future__ import annotations

from typing import Any

import click

from mocagen.cli.params import InputFile


def _overrides(pairs: tuple[str, ...], origin: str) -> dict[str, object]:
    """``--set KEY=VALUE`` pairs as the recipes read them (``recipe.load.parse_override``)."""
    from mocagen.recipe.load import parse_override

    return dict(parse_override(pair, origin) for pair in pairs)


@click.command("train")
@click.argument("config", type=InputFile())
@click.option("--set", "sets", multiple=True, metavar="KEY=VALUE", help="Override a config key, e.g. optim.steps=200.")
@click.option("--resume", is_flag=True, help="Continue from OUTPUT_DIR/ckpt-last.pt when it exists.")
@click.option("--ablation", "ablation_dir", type=click.Path(file_okay=False), default=None,
              help="Train the loss ablation (full, -msk, -adv, -rpj, supervised, -rec-rgr) into this directory and compare.")
@click.option("--keep", type=click.IntRange(min=0), default=None, metavar="K",
              help="Keep the newest K ckpt-STEP.pt files besides step 0 (default: output.keep, else all).")
@click.option("--eval-frames", type=click.IntRange(min=1), default=None,
              help="With --ablation: evaluate each variant on this many test frames spread over the split.")
@click.option("--no-progress", is_flag=True, help="No progress bar.")
def train(config: str, sets: tuple[str, ...], resume: bool, ablation_dir: str | None, keep: int | None,
          eval_frames: int | None, no_progress: bool) -> None:  # fmt: skip
    """Train on the shards named in CONFIG (docs/training.md)."""
    from mocagen.train.config import load_config

    overrides = _overrides(sets, config)
    if keep is not None:
        overrides["output.keep"] = keep
    cfg = load_config(config, overrides)
    if ablation_dir is not None:
        from mocagen.train.ablation import run_ablation

        _, table = run_ablation(cfg, ablation_dir, progress=lambda n: click.echo(f"== ablation variant {n}", err=True),
                                max_frames=eval_frames)  # fmt: skip
        click.echo(table)
        return
    from mocagen.train.trainer import train as run

    if no_progress:
        ckpt = run(cfg, resume=resume)
    else:
        bar_state: dict[str, str] = {}

        def show(_: object) -> str | None:
            return bar_state.get("text")

        bar: Any
        with click.progressbar(length=_total_steps(cfg), label="train", show_eta=True, item_show_func=show) as bar:

            def step(i: int, losses: dict[str, float]) -> None:
                bar_state["text"] = " ".join(f"{k}={v:.3g}" for k, v in losses.items())
                bar.update(1)

            ckpt = run(cfg, resume=resume, progress=step)
    click.echo(f"checkpoint: {ckpt}")


def _total_steps(cfg: object) -> int:
    from mocagen.shards.reader import open_dataset

    c = cfg  # TrainConfig
    if c.optim.steps is not None:  # type: ignore[attr-defined]
        return int(c.optim.steps)  # type: ignore[attr-defined]
    n = len(open_dataset(c.data.dataset)[c.data.split])  # type: ignore[attr-defined]
    return int(c.optim.epochs * max(n // max(c.data.batch_size, 1), 1))  # type: ignore[attr-defined]
