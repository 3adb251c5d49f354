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
}
# Run only when named: ``mocagen bench device`` is the one-GPU paper-scale run (minutes).
# ``mocagen bench timeline OUT`` reads a finished build's build_timeline.csv.
ON_DEMAND = {"device", "timeline"}


class _StageGroup(click.Group):
    def list_commands(self, ctx: click.Context) -> list[str]:
        return list(STAGES)

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name not in STAGES:
            return None
        try:
            cmd: click.Command = importlib.import_module(STAGES[cmd_name]).bench
        except ImportError as exc:  # e.g. the train bench without torch
            reason = str(exc)

            @click.command(cmd_name, help=f"(unavailable: {reason})")
            def unavailable() -> None:
                raise click.ClickException(f"bench {cmd_name} is unavailable: {reason}")

            return unavailable
        return cmd


@click.group(cls=_StageGroup, invoke_without_command=True)
@click.pass_context
def bench(ctx: click.Context) -> None:
    """Run benchmarks (no stage: all but device, --json not available)."""
    if ctx.invoked_subcommand is None:
        for name in (n for n in STAGES if n not in ON_DEMAND):
            click.echo(f"== bench {name}")
            try:
                cmd = importlib.import_module(STAGES[name]).bench
            except ImportError as exc:
                click.echo(f"  unavailable: {exc}")
                continue
            ctx.invoke(cmd)
