"""``mocagen inspect OUT``: frames, sequences, identities per split, bytes a frame, schema,
the GL renderer that drew the shards."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click


def dataset_summary(out_dir: str | Path) -> dict[str, Any]:
    """Counts per split from the manifest, stored bytes a frame per field from the shards."""
    import h5py
    import hdf5plugin  # noqa: F401 - Zstd shards

    from mocagen.errors import ShardError, first_line
    from mocagen.qa.checks import REPAIR
    from mocagen.shards.reader import read_manifest
    from mocagen.shards.schema import GL_ATTRS, SHARD_DIR

    out = Path(out_dir)
    m = read_manifest(out)
    per_field: dict[str, int] = {}
    renderers: set[tuple[str, ...]] = set()
    joints = 0
    atlas_versions: set[int] = set()
    for s in m["shards"]:
        path = out / SHARD_DIR / s["name"]
        if not path.is_file():
            raise ShardError(f"{path}: expected the shard the manifest lists, found no file; {REPAIR}")
        try:
            with h5py.File(path, "r", locking=False) as f:
                if all(k in f.attrs for k in GL_ATTRS):
                    renderers.add(tuple(str(f.attrs[k]) for k in GL_ATTRS))
                joints = max(joints, len(f.attrs.get("joint_names", ())))
                atlas_versions.add(int(f.attrs.get("atlas_version", 1)))
                for name, ds in f.items():
                    if hasattr(ds, "id") and not isinstance(ds, h5py.Group):
                        per_field[name] = per_field.get(name, 0) + int(ds.id.get_storage_size())
        except (OSError, KeyError) as exc:  # truncated or damaged file
            raise ShardError(f"{path}: expected a readable HDF5 shard of {s['bytes']} bytes, found "
                             f"{path.stat().st_size} bytes that do not open ({first_line(exc)}); {REPAIR}") from exc
    frames = max(int(m["frames"]), 1)
    return {
        "dir": str(out), "schema_version": m["schema_version"], "mocagen_version": m["mocagen_version"],
        "recipe_hash": m["recipe_hash"], "template_hash": m["template_hash"], "resolution": m["resolution"],
        "channels": m["channels"], "compression": m["compression"], "frames": m["frames"], "bytes": m["bytes"],
        "bytes_per_frame": m["bytes"] / frames,
        "bytes_per_frame_by_field": {k: v / frames for k, v in sorted(per_field.items(), key=lambda kv: -kv[1])},
        "splits": {k: {**v, "sequences": len(v["sequences"]), "identities": len(v["identities"])} for k, v in m["splits"].items()},
        "skipped": len(m["skipped"]),
        "atlas_versions": sorted(atlas_versions),  # chart layouts of U, V (1 where shards do not say)
        "joint_names": joints,  # count of the names the shards carry (0: written before they did)
        "gl_renderers": [dict(zip(GL_ATTRS, g, strict=True)) for g in sorted(renderers)],
    }


@click.command("inspect")
@click.argument("out_dir", metavar="OUT", type=click.Path(file_okay=False, exists=True))
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
def inspect_cmd(out_dir: str, as_json: bool) -> None:
    """Summarize a built dataset."""
    from mocagen.cli.jsonout import JsonOutput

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
               f"{c['codec']} level {c['level']}, {c['chunk_frames']}-frame chunks")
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
