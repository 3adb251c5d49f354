"""``mocagen export spin OUT --split test``: SPIN-style npz + DensePose IUV PNGs of a dataset."""

from __future__ import annotations

from pathlib import Path

import click


@click.group("export")
def export() -> None:
    """Export a built dataset for other trainers."""


@export.command("spin")
@click.argument("dataset", type=click.Path(exists=True, file_okay=False))
@click.option("--split", default="test", show_default=True)
@click.option("--dest", type=click.Path(file_okay=False), default=None,
              help="Output directory (default: DATASET/export/spin).")
@click.option("--limit", type=click.IntRange(min=1), default=None, help="Export at most this many frames.")
def spin(dataset: str, split: str, dest: str | None, limit: int | None) -> None:
    """Write DEST/SPLIT.npz (SPIN keys: docs/shards.md) and DEST/iuv/SPLIT/*.png."""
    from mocagen.shards.export import export_spin

    out = Path(dest) if dest else Path(dataset) / "export" / "spin"
    path = export_spin(dataset, out, split, limit)
    click.echo(f"wrote {path}")
