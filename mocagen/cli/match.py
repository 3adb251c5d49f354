"""``mocagen match IUV.png...``: dense correspondences for DensePose IUV images."""

from __future__ import annotations

from pathlib import Path

import click

from mocagen.cli.params import InputFile
from mocagen.report.jsonout import JsonOutput
from mocagen.report.options import FiniteRange


@click.command("match")
@click.argument("images", nargs=-1, required=True, type=InputFile())
@click.option("--tau", type=FiniteRange(0.01, 0.1), default=0.05, show_default=True,
              help="Largest (U, V) distance of a match.")
@click.option("--min-pairs", type=click.IntRange(min=1), default=200, show_default=True, help="Reject images with fewer pairs.")
@click.option("--template", "template_path", type=InputFile(), default=None,
              help="Template .npz (default: the cached one).")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default=None,
              help="Write NAME.match.npz per image here.")
@click.option("--json", "as_json", is_flag=True, help="JSON lines: one object per image instead of a table.")
def match(images: tuple[str, ...], tau: float, min_pairs: int, template_path: str | None, out_dir: str | None,
          as_json: bool) -> None:  # fmt: skip
    """Match every visible pixel to the template (k-D tree over its I, U, V); keep the most salient person."""
    with JsonOutput(as_json) as out:
        _match(images, tau, min_pairs, template_path, out_dir, as_json, out)


def _match(images: tuple[str, ...], tau: float, min_pairs: int, template_path: str | None, out_dir: str | None,
           as_json: bool, out: JsonOutput) -> None:  # fmt: skip
    from mocagen.body.template import load_template
    from mocagen.train.densepose_io import read_iuv_png
    from mocagen.train.match import Matcher, save_matches

    matcher = Matcher(load_template(template_path), tau=tau, min_pairs=min_pairs)
    rejected = 0
    for k, name in enumerate(images):
        res = matcher.match(read_iuv_png(name))
        if k == 0 and not as_json:  # after the first read: a bad first image is one line alone
            click.echo(f"{'image':40s} {'people':>6s} {'saliency':>9s} {'pairs':>7s}  status")
        rejected += not res.accepted
        s = float(res.saliency[res.kept]) if res.kept >= 0 else 0.0
        if out_dir:
            Path(out_dir).mkdir(parents=True, exist_ok=True)
            save_matches(Path(out_dir) / (Path(name).stem + ".match.npz"), res)
        status = "ok" if res.accepted else f"rejected (< {min_pairs} pairs)"
        if as_json:
            out.emit({"image": name, "people": res.people, "saliency": s, "pairs": len(res.vertices),
                      "accepted": res.accepted})  # fmt: skip
        else:
            click.echo(f"{name[-40:]:40s} {res.people:6d} {s:9.2f} {len(res.vertices):7d}  {status}")
    if rejected and not as_json:
        click.echo(f"{rejected} of {len(images)} images rejected", err=True)
