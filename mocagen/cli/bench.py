"""``mocagen bench STAGE``: benchmarks, one module per stage under mocagen.bench."""

from __future__ import annotations

import importlib

import click

# stage -> module defining a click command named ``bench``
STAGES = {
    "skinning": "mocagen.bench.skinning",
    "motion": "mocagen.bench.motion",
    "render": "mocagen.bench.render",
    "build": "mocagen.bench.build",
    "train": "mocagen.bench.train",
    "device": "mocagen.bench.device",
    "timeline": "mocagen.bench.timeline",
    "predict": "mocagen.bench.predict",
}
# Run only when named: ``mocagen bench device`` is the one-GPU paper-scale run (minutes).
# ``mocagen bench timeline OUT`` reads a finished build's build_timeline.csv.
# ``mocagen bench predict CKPT ...`` needs a trained checkpoint and DensePose output.
ON_DEMAND = {"device", "timeline", "predict"}


class _StageGroup(click.Group):
    def list_commands(self, ctx: click.Context) -> list[str]:
        return list(STAGES)

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name not in STAGES:
            return None
        # in-tree modules; an optional extra (torch) is required where a bench runs
        cmd: click.Command = importlib.import_module(STAGES[cmd_name]).bench
        return cmd


@click.group(cls=_StageGroup, invoke_without_command=True)
@click.pass_context
def bench(ctx: click.Context) -> None:
    """Run benchmarks (no stage: all but device, timeline and predict; --json not available)."""
    if ctx.invoked_subcommand is None:
        for name in (n for n in STAGES if n not in ON_DEMAND):
            click.echo(f"== bench {name}")
            ctx.invoke(importlib.import_module(STAGES[name]).bench)
