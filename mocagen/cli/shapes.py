"""``mocagen shapes sample | show``: identity banks."""

from __future__ import annotations

from pathlib import Path

import click
import numpy as np

from mocagen.cli.params import InputFile


@click.group()
def shapes() -> None:
    """Identity banks: 50 shape coefficients per body identity."""


@shapes.command("sample")
@click.option("--n", "n", type=click.IntRange(1, 1_000_000), default=2781, show_default=True, help="Identities.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True)
@click.option("--anny", "from_anny", is_flag=True,
              help="Sample new bodies from anny (extra 'template') instead of drawing from the shipped population.")
@click.option("--ages", type=click.Choice(["adult", "child", "elder"]), default="adult", show_default=True,
              help="Age range of --anny bodies (the shipped population is adult).")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True, help="Bank file (.npz or .csv).")
@click.option("--template", "template_path", type=InputFile(path_type=Path), default=None)
def sample_cmd(n: int, seed: int, from_anny: bool, ages: str, out: Path, template_path: Path | None) -> None:
    """Draw identities from the shipped population (the same on every machine), or sample
    new ones from anny with --anny, projected onto the template."""
    from mocagen.body.template import load_template
    from mocagen.sampling.identities import (
        draw_identities,
        sample_identity_bank,
        save_identity_bank,
    )

    if out.suffix.lower() not in (".npz", ".csv"):
        raise click.UsageError(f"--out: expected a bank file name ending .npz or .csv, found {out.name!r}")
    t = load_template(template_path)
    bank = sample_identity_bank(n, seed, t, ages=ages) if from_anny else draw_identities(n, seed, t)
    save_identity_bank(bank, out)
    click.echo(f"wrote {out}: {len(bank)} identities ({bank.source})")
    click.echo(_summary(bank))


@shapes.command("population")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True, help="Population .npz to write.")
@click.option("--n", "n", type=click.IntRange(1, 200_000), default=20_000, show_default=True, help="Bodies.")
@click.option("--seed", type=click.IntRange(min=0), default=20191027, show_default=True)
@click.option("--template", "template_path", type=InputFile(path_type=Path), default=None)
def population_cmd(out: Path, n: int, seed: int, template_path: Path | None) -> None:
    """Sample a body population from anny for a template (extra 'template'; ~90 s per 1,000 bodies)."""
    from mocagen.body.template import load_template
    from mocagen.sampling.population import derive_population

    t = load_template(template_path)
    click.echo(f"wrote {derive_population(t, out, n, seed)}: {n} bodies for template {t.content_hash[:12]}")


@shapes.command("show")
@click.argument("bank_path", type=InputFile(path_type=Path))
def show_cmd(bank_path: Path) -> None:
    """Summarize a bank: count, sexes, stature and BMI ranges."""
    from mocagen.sampling.identities import load_identity_bank

    bank = load_identity_bank(bank_path)
    click.echo(f"{bank_path}: {len(bank)} identities, betas {bank.betas.shape}")
    click.echo(_summary(bank))


def _summary(bank) -> str:
    lines = []
    meta = bank.meta
    if "sex" in meta and "stature_m" in meta:
        for sex in ("male", "female"):
            m = meta["sex"] == sex
            if m.any():
                s = meta["stature_m"][m]
                lines.append(f"  {sex}: {int(m.sum())}, stature {s.mean():.3f} m (SD {s.std():.3f})")
    if "bmi" in meta:
        b = meta["bmi"]
        lines.append(f"  BMI {b.min():.1f} .. {b.max():.1f} (median {np.median(b):.1f})")
    return "\n".join(lines) if lines else "  (no metadata)"
