"""The summary of a built dataset (``mocagen inspect OUT``, ``mocagen bench build``):
frames, clips, sequences, identities per split from the manifest, stored bytes a frame
per field, the atlas versions, joint names and GL renderers the shards carry."""

from __future__ import annotations

from pathlib import Path
from typing import Any


def _summary_fields(m: dict[str, Any], out: Path) -> dict[str, Any]:
    """The manifest keys inspect shows, each checked for its type."""
    from mocagen.errors import ShardError
    from mocagen.shards.integrity import repair_hint
    from mocagen.shards.schema import MANIFEST_KEYS, SPLIT_COUNTS

    for key, kind in MANIFEST_KEYS.items():
        if not isinstance(m.get(key), kind):
            raise ShardError(f"{out / 'manifest.json'}: {key}: expected {kind.__name__}, found {m.get(key)!r}; "
                             f"{repair_hint(out)}")
    if len(m["resolution"]) != 2 or not all(isinstance(v, int) for v in m["resolution"]):
        raise ShardError(f"{out / 'manifest.json'}: resolution: expected [width, height], found {m['resolution']!r}; "
                         f"{repair_hint(out)}")
    for name, v in m["splits"].items():
        if not isinstance(v, dict) or not all(isinstance(v.get(k), int) for k in SPLIT_COUNTS) \
                or not all(isinstance(v.get(k), list) for k in ("sequences", "identities")):
            raise ShardError(f"{out / 'manifest.json'}: splits.{name}: expected {', '.join(SPLIT_COUNTS)} counts "
                             f"and sequences, identities lists, found {str(v)[:80]!r}; {repair_hint(out)}")
    return {k: m[k] for k in MANIFEST_KEYS}


def dataset_summary(out_dir: str | Path) -> dict[str, Any]:
    """Counts per split from the manifest, stored bytes a frame per field from the shards.
    Every shard's header is checked first, as the reader does (``open_dataset``)."""
    from mocagen.shards.reader import open_dataset, read_manifest
    from mocagen.shards.schema import GL_ATTRS

    out = Path(out_dir)
    doc = read_manifest(out)
    m = _summary_fields(doc, out)
    ds = open_dataset(out)
    try:
        metas = [s for split in ds.splits for s in ds[split].shards]
        per_field = ds.stored_bytes()
    finally:
        ds.close()
    renderers = {tuple(str(s.attrs[k]) for k in GL_ATTRS) for s in metas if all(k in s.attrs for k in GL_ATTRS)}
    joints = max((len(s.attrs.get("joint_names", ())) for s in metas), default=0)
    atlas_versions = {s.atlas_version for s in metas}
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
