"""``mocagen inspect OUT``: frames, sequences, identities per split, bytes a frame, schema,
the GL renderer that drew the shards."""

from __future__ import annotations

import click


@click.command("inspect")
@click.argument("out_dir", metavar="OUT", type=click.Path(file_okay=False, exists=True))
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
def inspect_cmd(out_dir: str, as_json: bool) -> None:
    """Summarize a built dataset."""
    from mocagen.report.jsonout import JsonOutput
    from mocagen.report.summary import dataset_summary

    with JsonOutput(as_json) as out:
        s = dataset_summary(out_dir)
        if as_json:
            out.emit(s, indent=1)
    if as_json:
        return
    c = s["compression"]
    click.echo(f"dataset {s['dir']}: schema v{s['schema_version']}, mocagen {s['mocagen_version']}, "
               f"recipe {s['recipe_hash'][:12]}, template {s['template_hash'][:12]}, "
               f"atlas version {'/'.join(str(v) for v in s['atlas_versions']) or '-'}")
    click.echo(f"  {s['resolution'][0]}x{s['resolution'][1]} px, channels {', '.join(s['channels'])}, "
               f"{c.get('codec')} level {c.get('level')}, {c.get('chunk_frames')}-frame chunks")
    click.echo(f"  {'split':<6} {'frames':>9} {'clips':>7} {'sequences':>9} {'identities':>10} {'shards':>6} {'MB':>9} {'KB/frame':>8}")
    for name, v in s["splits"].items():
        kb = v["bytes"] / max(v["frames"], 1) / 1e3
        click.echo(f"  {name:<6} {v['frames']:>9} {v['clips']:>7} {v['sequences']:>9} {v['identities']:>10} "
                   f"{v['shards']:>6} {v['bytes'] / 1e6:>9.1f} {kb:>8.2f}")
    from mocagen.shards.channels import IMAGE_CHANNELS

    gt = sum(b for k, b in s["bytes_per_frame_by_field"].items() if k not in IMAGE_CHANNELS)
    parts = ", ".join(f"{k} {b / 1e3:.2f}" for k, b in s["bytes_per_frame_by_field"].items() if k in IMAGE_CHANNELS)
    click.echo(f"  KB a frame: {s['bytes_per_frame'] / 1e3:.2f} in all; {parts}; ground truth {gt / 1e3:.2f}")
    for g in s["gl_renderers"]:
        click.echo(f"  rendered by: {g['gl_renderer']} ({g['gl_vendor']}; GL {g['gl_version']})")
    if s["joint_names"]:
        click.echo(f"  joint names in the shards: {s['joint_names']} (mocagen.shards.open_dataset(OUT).joint_names)")
    click.echo(f"  skipped inputs: {s['skipped']}")
