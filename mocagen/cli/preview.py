"""``mocagen preview OUT|RECIPE``: a contact sheet PNG (and optionally a GIF of one clip)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click
import numpy as np

from mocagen.cli.params import InputFile


def _dataset_frames(out: Path, n: int, clip_id: str | None) -> tuple[list[tuple[dict, str]], Any, Any]:
    from mocagen.errors import ShardError
    from mocagen.qa.checks import find_template
    from mocagen.shards.reader import open_dataset, read_manifest

    manifest = read_manifest(out)
    ds = open_dataset(out)
    template = find_template(out, manifest)
    clips = [(split, c) for split in ds.splits for c in ds[split].clips()]
    if not clips:
        raise ShardError(f"{out}: expected frames to preview, found no clip in {ds.splits or 'any split'}")
    chosen = None
    if clip_id is not None:
        for split, c in clips:
            if clip_id in (c.sequence_id, f"{c.sequence_id}:{c.identity_id}", f"{c.sequence_index}:{c.identity_index}"):
                chosen = (split, c)
                break
        if chosen is None:
            raise ShardError(f"{out}: --clip {clip_id!r}: expected a sequence id, SEQ_ID:IDENTITY_ID or SEQ:ID indices; "
                             f"e.g. {clips[0][1].sequence_id!r}")
    picks: list[tuple[str, int]] = []
    if chosen:
        split, c = chosen
        picks = [(split, int(i)) for i in np.unique(np.linspace(c.start, c.start + c.num_frames - 1, min(n, c.num_frames)).round())]
    else:
        per = max(1, n // max(1, len(ds.splits)))
        for split in ds.splits:
            m = len(ds[split])
            picks += [(split, int(i)) for i in np.unique(np.linspace(0, m - 1, min(per, m)).round())]
    frames = []
    for split, i in picks[:n]:
        fr = ds[split].read(i)
        c = next(c for s, c in clips if s == split and c.start <= i < c.start + c.num_frames)
        frames.append((fr, f"{split} {c.sequence_id[:20]} {c.identity_id[:14]} f{int(fr['frame_index'])}"))
    return frames, template, (ds, chosen or (clips[0] if clips else None))


@click.command("preview")
@click.argument("target", metavar="OUT|RECIPE", type=InputFile(dir_okay=True))
@click.option("--n", "n", type=click.IntRange(1, 4096), default=16, show_default=True, help="Frames on the sheet.")
@click.option("--clip", "clip_id", default=None, help="Only this clip: SEQUENCE_ID, SEQUENCE_ID:IDENTITY_ID or SEQ:ID indices.")
@click.option("--gif", is_flag=True, help="Also write an animated GIF of the clip (--clip, or the first one).")
@click.option("--out", "out_path", default=None, type=click.Path(dir_okay=False), help="PNG path (default OUT/preview.png).")
@click.option("--cols", type=click.IntRange(1, 64), default=4, show_default=True, help="Tiles per row.")
@click.option("--no-shaded", is_flag=True, help="Leave out the shaded view beside each IUV tile.")
@click.option("--texture", "texture_path", default=None, type=click.Path(dir_okay=False),
              help="Also paint each frame with this DensePose-layout atlas image (6 x 4 charts).")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help="Recipe override (RECIPE only).")
def preview(target: str, n: int, clip_id: str | None, gif: bool, out_path: str | None, cols: int,
            no_shaded: bool, texture_path: str | None, overrides: tuple[str, ...]) -> None:
    """Contact sheet of a built dataset (OUT) or of a few frames of a recipe, rendered now."""
    from mocagen.qa import preview as pv
    from mocagen.qa.texture import load_texture_atlas

    texture = load_texture_atlas(texture_path) if texture_path else None
    path = Path(target)
    ctx = None
    if path.is_dir():
        if overrides:
            raise click.UsageError(f"--set: expected a RECIPE to override, found the built dataset {target}")
        frames, template, ctx = _dataset_frames(path, n, clip_id)
        default = path / "preview.png"
        if out_path is None and not pv.writable_dir(path):  # a finished dataset on read-only storage
            default = Path.cwd() / f"{path.resolve().name}-preview.png"
            click.echo(f"{path}: read-only; writing the preview to {default} (--out PATH to choose)", err=True)
    else:
        from mocagen.pipeline import recipe_frames
        from mocagen.recipe import load_recipe

        recipe = load_recipe(path, overrides)
        frames, template = recipe_frames(recipe, n)
        default = Path(recipe.output.dir) / "preview.png"
    tiles = [pv.frame_tile(fr, cap, None if no_shaded else template, None if no_shaded else pv.posed_vertices(template, fr),
                           texture) for fr, cap in frames]  # fmt: skip
    png = pv.write_png(Path(out_path) if out_path else default, pv.contact_sheet(tiles, cols))
    click.echo(f"wrote {png} ({len(tiles)} frames)")
    if gif and ctx is not None and ctx[1] is not None:
        ds, (split, c) = ctx
        imgs = []
        for i in range(c.start, c.start + min(c.num_frames, 150)):
            fr = ds[split].read(i, ["iuv", "joints2d", "joints_vis"])
            imgs.append(pv.draw_skeleton(pv.colorize_iuv(fr["iuv"]), fr["joints2d"], fr["joints_vis"]))
        g = pv.write_gif(png.with_suffix(".gif"), imgs)
        click.echo(f"wrote {g} ({len(imgs)} frames of {c.sequence_id} / {c.identity_id})")
    elif gif:
        click.echo("--gif: only for a built dataset (OUT)", err=True)
