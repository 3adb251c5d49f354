"""The ``mocagen`` command line. Subcommands live one per module and are imported
only when invoked, so ``mocagen --help`` starts fast and works without GL or torch.
"""

from __future__ import annotations

import importlib
import logging
import sys
from typing import Any

import click

from mocagen import __version__
from mocagen.errors import MocagenError

# name -> (module, attribute, one-line help). Each module defines a click command/group,
# imported on first use (an in-tree module: an ImportError there is a bug, not a missing extra).
SUBCOMMANDS: dict[str, tuple[str, str, str]] = {
    "template": ("mocagen.cli.template", "template", "Build, check and show the body template."),
    "shapes": ("mocagen.cli.shapes", "shapes", "Sample and check identity banks (shape coefficients)."),
    "motions": ("mocagen.cli.motions", "motions", "Inspect, convert, check and synthesize motion clips."),
    "build": ("mocagen.cli.build", "build", "Build a dataset from a recipe."),
    "preview": ("mocagen.cli.preview", "preview", "Contact sheet of a dataset or a recipe."),
    "inspect": ("mocagen.cli.inspect", "inspect_cmd", "Summarize a built dataset."),
    "validate": ("mocagen.cli.validate", "validate", "Check a built dataset against its manifest."),
    "export": ("mocagen.cli.export", "export", "Export shards for other trainers (SPIN)."),
    "train": ("mocagen.cli.train", "train", "Train the DenseRaC model on shards."),
    "evaluate": ("mocagen.cli.evaluate", "evaluate", "Evaluate a checkpoint on a dataset split."),
    "match": ("mocagen.cli.match", "match", "Dense correspondences for DensePose IUV images."),
    "predict": ("mocagen.cli.predict", "predict", "3-D bodies from DensePose output with a trained checkpoint."),
    "bench": ("mocagen.cli.bench", "bench", "Benchmarks: skinning, motion, render, build, train; device, timeline, predict when named."),
}


class LazyGroup(click.Group):
    """A click group whose subcommands are imported on first use."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(SUBCOMMANDS)

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name not in SUBCOMMANDS:
            return None
        module_name, attr, _ = SUBCOMMANDS[cmd_name]
        cmd: click.Command = getattr(importlib.import_module(module_name), attr)
        return cmd


@click.group(cls=LazyGroup)
@click.version_option(__version__, prog_name="mocagen")
@click.option("--debug", is_flag=True, help="Show tracebacks and debug logging.")
@click.pass_context
def cli(ctx: click.Context, debug: bool) -> None:
    """mocagen: synthetic IUV datasets of posed human bodies (DenseRaC / MOCA style)."""
    ctx.ensure_object(dict)
    ctx.obj["debug"] = debug
    logging.basicConfig(
        level=logging.DEBUG if debug else logging.INFO,
        format="%(levelname)s %(name)s: %(message)s" if debug else "%(message)s",
    )
    if not debug:
        quiet_third_parties()


def _own_record(record: logging.LogRecord) -> bool:
    return record.name == "root" or record.name == "mocagen" or record.name.startswith("mocagen.")


def quiet_third_parties() -> None:
    """stderr carries mocagen's own log lines, warnings and errors only (``--debug`` shows the
    rest): other libraries' log records (PyOpenGL's "No OpenGL_accelerate module loaded") and
    Python warnings (loky's note about a stopped worker on a resumed build) are dropped, here
    and, through PYTHONWARNINGS, in the worker processes a build starts."""
    import os
    import warnings

    for handler in logging.getLogger().handlers:
        handler.addFilter(_own_record)
    warnings.filterwarnings("ignore")
    warnings.filterwarnings("default", module=r"mocagen(\.|$)")
    os.environ["PYTHONWARNINGS"] = "ignore"


def main(argv: list[str] | None = None) -> Any:
    """Entry point: mocagen errors become one line on stderr and a non-zero exit."""
    args = sys.argv[1:] if argv is None else argv
    debug = "--debug" in args
    try:
        return cli.main(args=args, prog_name="mocagen", standalone_mode=False)
    except click.exceptions.Exit as exc:
        return exc.exit_code
    except click.UsageError as exc:  # a bad option value, an unknown option, a missing argument
        cmd = exc.ctx.command_path if exc.ctx is not None else "mocagen"
        click.echo(f"error: {cmd}: {_one_line(exc.format_message())} (see '{cmd} --help')", err=True)
        sys.exit(exc.exit_code)
    except click.ClickException as exc:
        click.echo(f"error: {_one_line(exc.format_message())}", err=True)
        sys.exit(exc.exit_code)
    except (click.exceptions.Abort, KeyboardInterrupt):
        click.echo("Aborted.", err=True)
        sys.exit(130)
    except MocagenError as exc:
        if debug:
            raise
        click.echo(f"error: {exc}", err=True)
        sys.exit(exc.exit_code)
    except OSError as exc:
        # a path the system refuses (an --out under a file, a full disk, no permission):
        # every writer publishes atomically, so nothing half-written is left behind
        if debug:
            raise
        click.echo(f"error: {os_error_line(exc)}", err=True)
        sys.exit(2)


def _one_line(text: str) -> str:
    return " ".join(text.split())


def os_error_line(exc: OSError) -> str:
    """``PATH: reason`` of an OSError (``PATH -> PATH2: reason`` for a rename)."""
    reason = exc.strerror or str(exc)
    if exc.filename is None:
        return reason
    where = str(exc.filename) if exc.filename2 is None else f"{exc.filename} -> {exc.filename2}"
    return f"{where}: {reason}"


if __name__ == "__main__":  # pragma: no cover
    main()
