"""``mocagen template build | check | show``."""

from __future__ import annotations

from pathlib import Path

import click

from mocagen.cli.params import InputFile


@click.group()
def template() -> None:
    """Build, check and show the body template (58 joints, 50 betas, IUV atlas)."""


@template.command("build")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path),
              help="Output .npz (default: $MOCAGEN_CACHE/template-v2.npz; the shipped template is never overwritten).")
@click.option("--seed", type=click.IntRange(min=0), default=None, help="Population seed (default: the fixed built-in one).")
@click.option("--n-fit", type=int, default=None, help="Bodies the PCA is fitted on (default 1500).")
@click.option("--force", is_flag=True, help="Rebuild even if the file exists.")
def build_cmd(out: Path | None, seed: int | None, n_fit: int | None, force: bool) -> None:
    """Re-derive the template from anny (needs the 'template' extra; a few minutes).

    Builds use the template that ships with mocagen; a derived one is used where a recipe
    names it (sources.template). 'mocagen template check FILE' compares it with the shipped one."""
    from mocagen.body.derive import build_template
    from mocagen.body.template import derived_template_path, load_template

    path = out or derived_template_path()
    if path.exists() and not force:
        t = load_template(path)
        click.echo(f"{path}: template exists ({t.content_hash[:12]}); use --force to rebuild")
        return
    opts = {k: v for k, v in (("seed", seed), ("n_fit", n_fit)) if v is not None}
    t = build_template(path, **opts)
    figs = t.meta
    click.echo(f"{path}: {t.num_vertices} vertices, {len(t.faces)} faces, 58 joints, {t.num_betas} betas, "
               f"hash {t.content_hash[:12]}, {figs['build_seconds']} s")  # fmt: skip
    rm = figs["pca_heldout_rmse_mm"]
    click.echo(f"held-out PCA RMSE: {rm['10']:.2f} mm @10, {rm['50']:.2f} mm @50")


@template.command("rechart")
@click.argument("file", type=InputFile(path_type=Path))
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), help="Output .npz (default: $MOCAGEN_CACHE/template-v2.npz).")
def rechart_cmd(file: Path, out: Path | None) -> None:
    """Rebuild the atlas of a template file (e.g. a format-1 template-v1.npz) in DensePose's
    chart layout from its own geometry; numpy + scipy only, a few seconds."""
    from mocagen.body.atlas import rechart
    from mocagen.body.template import derived_template_path, load_template, save_template

    src = file
    t = load_template(src, verify=True)
    new = rechart(t)
    dest = out or derived_template_path()
    digest = save_template(new, dest)
    click.echo(f"{dest}: atlas version {new.atlas_version} from {src} (atlas version {t.atlas_version}), hash {digest[:12]}")


@template.command("check")
@click.argument("file", required=False, type=InputFile(path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
@click.option("--n-heldout", type=click.IntRange(min=0), default=200, show_default=True, help="New bodies to measure (0: use the build record).")
@click.option("--charts", is_flag=True, help="Also render the template (GL) and compare its charts' along-axis "
              "statistics with the figures measured on DensePose's images, part by part.")
def check_cmd(file: Path | None, as_json: bool, n_heldout: int, charts: bool) -> None:
    """Recompute the template's figures; exit 1 when one misses its bound. A FILE other
    than the shipped template is also compared with the shipped one (micrometres)."""
    from mocagen.body.check import Check, check_template, compare_templates
    from mocagen.body.template import load_template, shipped_template_path
    from mocagen.report.jsonout import JsonOutput

    with JsonOutput(as_json) as out:  # anny brings Warp, whose banner goes to stderr
        t = load_template(file, verify=True)
        report = check_template(t, n_heldout=n_heldout)
        shipped = load_template(shipped_template_path())
        versus = compare_templates(t, shipped) if file is not None and t.content_hash != shipped.content_hash else None
        if versus is not None:
            report.checks += [Check(f"vs shipped: {c.name}", c.value, c.bound, c.ok) for c in versus.checks]
            report.figures["vs_shipped"] = versus.figures
        if charts:
            from mocagen.qa.chart_frames import chart_check

            columns, failures = chart_check(t)
            report.figures["charts"] = columns
            report.add("parts whose charts differ from DensePose's", [f.split(":")[0] for f in failures], "none", not failures)
        if as_json:
            out.emit(report.as_dict(), indent=1, default=float)
    if not as_json:
        same = "the shipped template" if t.content_hash == shipped.content_hash else f"shipped: {shipped.content_hash[:12]}"
        click.echo(f"template {t.content_hash[:12]} ({same}; {report.figures['heldout_source']})")
        for c in report.checks:
            value = c.value if not isinstance(c.value, float) else f"{c.value:.4g}"
            click.echo(f"  {'ok ' if c.ok else 'BAD'} {c.name}: {value}  [{c.bound}]")
        d = report.figures["distortion_deg"]
        click.echo(f"  --- UV angle distortion: mean {d['mean']:.2f} deg, p95 {d['p95']:.2f} deg")
        if charts:
            from mocagen.qa.chart_stats import format_table

            cols = report.figures["charts"]
            click.echo(format_table({"DensePose real": cols["real"], "DensePose synth": cols["synth"], "built": cols["built"]}))
        jr = report.figures.get("joint_regressor_heldout_error_mm") or {}
        if jr:
            click.echo(f"  --- joint regressor vs anny joints: mean {jr['mean']:.1f} mm, max {jr['max']:.1f} mm")
    if not report.ok:
        raise SystemExit(1)


@template.command("show")
@click.argument("file", required=False, type=InputFile(path_type=Path))
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=Path("template.png"), show_default=True)
def show_cmd(file: Path | None, out: Path) -> None:
    """Write a PNG: the template coloured by part (front, back) and the 24 UV charts."""
    from mocagen.body.atlas_show import write_atlas_png
    from mocagen.body.template import load_template

    t = load_template(file)
    write_atlas_png(t.vertices, t.faces, t.face_parts, t.corner_uv, out)
    click.echo(f"wrote {out}")
