"""``mocagen inspect OUT``: frames, sequences, identities per split, bytes a frame, schema,
the GL renderer that drew the shards."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click


def _storage_by_field(out: Path, manifest: dict[str, Any]) -> dict[str, int]:
    """Stored bytes of each dataset summed over the shards (headers already checked)."""
    import h5py

    from mocagen.shards.integrity import damaged
    from mocagen.shards.schema import SHARD_DIR

    per_field: dict[str, int] = {}
    for s in manifest["shards"]:
        path = out / SHARD_DIR / s["name"]
        try:
            with h5py.File(path, "r", locking=False) as f:
                for name, ds in f.items():
                    if isinstance(ds, h5py.Dataset):
                        per_field[name] = per_field.get(name, 0) + int(ds.id.get_storage_size())
        except Exception as exc:  # noqa: BLE001 - changed since it was opened
            raise damaged(path, "HDF5 header", exc) from None
    return per_field


def _summary_fields(m: dict[str, Any], out: Path) -> dict[str, Any]:
    """The manifest keys inspect shows, each checked for its type."""
    from mocagen.errors import ShardError
    from mocagen.shards.integrity import repair_hint

    kinds = {"schema_version": int, "mocagen_version": str, "recipe_hash": str, "template_hash": str,
             "resolution": list, "channels": list, "compression": dict, "frames": int, "bytes": int,
             "splits": dict, "skipped": list}
    for key, kind in kinds.items():
        if not isinstance(m.get(key), kind):
            raise ShardError(f"{out / 'manifest.json'}: {key}: expected {kind.__name__}, found {m.get(key)!r}; "
                             f"{repair_hint(out)}")
    if len(m["resolution"]) != 2 or not all(isinstance(v, int) for v in m["resolution"]):
        raise ShardError(f"{out / 'manifest.json'}: resolution: expected [width, height], found {m['resolution']!r}; "
                         f"{repair_hint(out)}")
    for name, v in m["splits"].items():
        if not isinstance(v, dict) or not all(isinstance(v.get(k), int) for k in ("frames", "clips", "shards", "bytes")) \
                or not all(isinstance(v.get(k), list) for k in ("sequences", "identities")):
            raise ShardError(f"{out / 'manifest.json'}: splits.{name}: expected frames, clips, shards, bytes counts "
                             f"and sequences, identities lists, found {str(v)[:80]!r}; {repair_hint(out)}")
    return {k: m[k] for k in kinds}


def dataset_summary(out_dir: str | Path) -> dict[str, Any]:
    """Counts per split from the manifest, stored bytes a frame per field from the shards.
    Every shard's header is checked first, as the reader does (``open_dataset``)."""
    from mocagen.shards.reader import open_dataset, read_manifest
    from mocagen.shards.schema import GL_ATTRS

    out = Path(out_dir)
    doc = read_manifest(out)
    m = _summary_fields(doc, out)
    ds = open_dataset(out)
    metas = [s for split in ds.splits for s in ds[split].shards]
    renderers = {tuple(str(s.attrs[k]) for k in GL_ATTRS) for s in metas if all(k in s.attrs for k in GL_ATTRS)}
    joints = max((len(s.attrs.get("joint_names", ())) for s in metas), default=0)
    atlas_versions = {s.atlas_version for s in metas}
    per_field = _storage_by_field(out, doc)
    frames = max(m["frames"], 1)
    return {
        "dir": str(out), "schema_version": m["schema_version"], "mocagen_version": m["mocagen_version"],
        "recipe_hash": m["recipe_hash"], "template_hash": m["template_hash"], "resolution": m["resolution"],
        "channels": m["channels"], "compression": m["compression"], "frames": m["frames"], "bytes": m["bytes"],
        "bytes_per_frame": m["bytes"] / frames,
        "bytes_per_frame_by_field": {k: v / frames for k, v in sorted(per_field.items(), key=lambda kv: -kv[1])},
        "splits": {k: {**v, "sequences": len(v["sequences"]), "identities": len(v["identities"])} for k, v in m["splits"].items()},
        "skipped": len(m["skipped"]),
        "atlas_versions": sorted(atlas_versions),  # chart layouts of U, V (1 where shards do not say)
        "joint_names": joints,  # count of the names the shards carry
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
