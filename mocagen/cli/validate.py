"""``mocagen validate OUT``: manifest keys, hashes, schema, split disjointness, ground-truth checks."""

from __future__ import annotations

import click


@click.command("validate")
@click.argument("out_dir", metavar="OUT", type=click.Path(file_okay=False, exists=True))
@click.option("--sample", default=24, show_default=True, type=click.IntRange(min=1),
              help="Frames checked against their pixels (at most every frame of the dataset).")
@click.option("--template", "template_path", default=None, help="Template file (default: the recipe's or the cached one).")
@click.option("--json", "as_json", is_flag=True, help="Print the findings as JSON.")
def validate(out_dir: str, sample: int, template_path: str | None, as_json: bool) -> None:
    """Check a built dataset; exits 1 when any check fails."""
    from mocagen.qa.checks import validate_dataset
    from mocagen.report.jsonout import JsonOutput

    with JsonOutput(as_json) as out:
        findings = validate_dataset(out_dir, sample=sample, template_path=template_path)
        if as_json:
            out.emit([f.__dict__ for f in findings], indent=1)
    failed = [f for f in findings if not f.ok]
    if not as_json:
        for f in findings:
            click.echo(f.line())
        click.echo(f"{len(findings) - len(failed)}/{len(findings)} checks passed" + (f", {len(failed)} FAILED" if failed else ""))
    if failed:
        raise click.exceptions.Exit(1)
