"""``mocagen motions``: inspect, convert, check and synthesize motion clips."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import click

from mocagen.errors import MocagenError
from mocagen.report.jsonout import JsonOutput
from mocagen.report.options import FiniteRange

_map_option = click.option("--map", "joint_map", default=None, metavar="NAME|FILE.yaml",
                           help="Joint map: a built-in name or a YAML file (default: detect).")  # fmt: skip
_unit_option = click.option("--unit-scale", type=FiniteRange(min=0.0, min_open=True), default=None, metavar="M",
                            help="Metres per file unit (default: inferred).")  # fmt: skip
_template_option = click.option("--template", "template_path", type=click.Path(dir_okay=False), default=None,
                                help="Body template .npz (default: the cached one).")  # fmt: skip


def _template(path: str | None) -> Any:
    from mocagen.body.template import load_template

    return load_template(path)


@click.group("motions")
def motions() -> None:
    """Inspect, convert, check and synthesize motion clips."""


def _inspect_one(path: str, joint_map: str | None, unit_scale: float | None) -> dict[str, Any]:
    from mocagen.body.skeleton import JOINT_NAMES
    from mocagen.motion import load_motion
    from mocagen.retarget.maps import get_map

    clip = load_motion(path, unit_scale=unit_scale)
    info: dict[str, Any] = {
        "file": path, "joints": clip.num_joints, "joint_names": list(clip.joint_names), "fps": clip.fps,
        "frames": clip.num_frames, "duration_s": (clip.num_frames - 1) / clip.fps if clip.fps else 0.0,
        "unit_scale_m": clip.unit_scale, "units": str(clip.meta.get("units", "")), "up_axis": clip.up_axis,
    }  # fmt: skip
    try:
        jmap = get_map(joint_map, clip.joint_names, path)
        covered = jmap.resolve(clip.joint_names)
        info.update(joint_map=jmap.name, coverage=len(covered) + 1,
                    covered=["root"] + [JOINT_NAMES[j] for j in sorted(covered)])  # fmt: skip
    except MocagenError as exc:
        info.update(joint_map=None, coverage=0, error=str(exc))
    return info


@motions.command("inspect")
@click.argument("files", nargs=-1, required=True, type=click.Path())
@_map_option
@_unit_option
@click.option("--json", "as_json", is_flag=True, help="JSON lines: one object per file.")
def inspect_cmd(files: tuple[str, ...], joint_map: str | None, unit_scale: float | None, as_json: bool) -> None:
    """Joints, fps, frames, duration, units, detected map and coverage of FILES
    (--json: JSON lines, one object per file)."""
    failed = 0
    with JsonOutput(as_json) as out:
        for path in files:
            try:
                info = _inspect_one(path, joint_map, unit_scale)
            except MocagenError as exc:
                click.echo(f"error: {exc}", err=True)
                failed += 1
                continue
            if as_json:
                out.emit(info)
                continue
            click.echo(f"{path}\n  joints {info['joints']}, {info['frames']} frames at {info['fps']:.4g} fps "
                       f"({info['duration_s']:.2f} s), {info['unit_scale_m']:.6g} m/unit ({info['units']}), "
                       f"{info['up_axis'].upper()} up")  # fmt: skip
            if info["joint_map"]:
                click.echo(f"  map {info['joint_map']}: {info['coverage']}/58 template joints: {', '.join(info['covered'])}")
            else:
                click.echo(f"  no joint map: {info.get('error')}")
    if failed:
        sys.exit(2)


@motions.command("convert")
@click.argument("files", nargs=-1, required=True, type=click.Path())
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False), help="Output directory.")
@_map_option
@_unit_option
@_template_option
def convert(files: tuple[str, ...], out_dir: str, joint_map: str | None, unit_scale: float | None,
            template_path: str | None) -> None:  # fmt: skip
    """Retarget FILES onto the template and write OUT/<name>.npz (docs/retarget.md, 'Retargeted clip')."""
    from mocagen.retarget.cache import save_clip

    template = _template(template_path)
    failures: list[tuple[str, str]] = []
    for path in files:
        try:
            clip = _finite_clip(path, template, joint_map, unit_scale)
            dest = save_clip(clip, Path(out_dir) / (Path(path).stem + ".npz"))
            click.echo(f"{path} -> {dest} ({clip.num_frames} frames, map {clip.joint_map}, "
                       f"{int(clip.coverage.sum())}/58 joints)")  # fmt: skip
        except MocagenError as exc:
            failures.append((path, str(exc)))
    if len(files) == 1 and failures:
        click.echo(f"error: {failures[0][1]}", err=True)
        sys.exit(2)
    if failures:
        click.echo(f"{len(failures)} of {len(files)} files failed:", err=True)
        for path, reason in failures:
            click.echo(f"  {reason if reason.startswith(path) else f'{path}: {reason}'}", err=True)
        sys.exit(2)


def _finite_clip(path: str, template: Any, joint_map: str | None = None, unit_scale: float | None = None) -> Any:
    """The retargeted clip of ``path`` (through the clip cache), InputFileError naming the file and
    the first frame when it holds NaN or infinite values (never written, never counted)."""
    import numpy as np

    from mocagen.errors import InputFileError
    from mocagen.retarget.cache import retarget_file

    with np.errstate(all="ignore"):  # a non-finite result is refused below in one line
        clip = retarget_file(path, template, joint_map, unit_scale)
    ok = np.isfinite(clip.theta).all(axis=(1, 2)) & np.isfinite(clip.root_translation).all(axis=1)
    if not ok.all():
        frame = int(np.argmin(ok))
        raise InputFileError(path, f"frame {frame}", "a finite retargeted motion (theta, root_translation)",
                             f"NaN or infinite values in {int((~ok).sum())} of {len(ok)} frames at {clip.fps:g} fps")  # fmt: skip
    return clip


@motions.command("check")
@click.argument("files", nargs=-1, required=True, type=click.Path())
@_map_option
@_unit_option
@_template_option
@click.option("--json", "as_json", is_flag=True, help="JSON lines: one object per file.")
def check(files: tuple[str, ...], joint_map: str | None, unit_scale: float | None, template_path: str | None,
          as_json: bool) -> None:  # fmt: skip
    """Retarget error table of FILES; exits 1 when a bound is missed (docs/retarget.md, 'Check table';
    --json: JSON lines, one object per file)."""
    from mocagen.motion import load_motion
    from mocagen.retarget.check import BOUNDS, check_transfer
    from mocagen.retarget.transfer import transfer

    bad = 0
    with JsonOutput(as_json) as out:
        template = _template(template_path)
        if not as_json:
            click.echo(f"{'file':40s} {'map':13s} {'frames':>6s} {'bones':>5s} {'med°':>6s} {'p95°':>6s} {'max°':>6s} "
                       f"{'contacts':>8s} {'foot cm':>7s} {'ground cm':>9s} {'NaN':>4s}  ok")  # fmt: skip
        for path in files:
            try:
                row = check_transfer(transfer(load_motion(path, unit_scale=unit_scale), template, joint_map))
            except MocagenError as exc:
                bad += 1
                out.emit({"file": path, "error": str(exc), "ok": False}) if as_json else click.echo(f"{path}: error: {exc}")
                continue
            bad += not row.ok
            if as_json:
                out.emit(row.as_dict())
            else:
                click.echo(f"{Path(path).name[:40]:40s} {row.joint_map[:13]:13s} {row.frames:6d} {row.bones:5d} "
                           f"{row.angle_median_deg:6.3f} {row.angle_p95_deg:6.3f} {row.angle_max_deg:6.2f} "
                           f"{row.contact_frames:8d} {row.contact_height_max_cm:7.2f} {row.ground_min_cm:9.2f} "
                           f"{row.nan_count:4d}  {'yes' if row.ok else 'NO'}")  # fmt: skip
    if not as_json:
        click.echo(f"bounds: median < {BOUNDS['angle_median_deg']} deg, p95 < {BOUNDS['angle_p95_deg']} deg, "
                   f"foot at contacts <= {BOUNDS['contact_height_max_cm']} cm, no NaN")  # fmt: skip
    if bad:
        sys.exit(1)


@motions.command("synth")
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False), help="Output directory.")
@click.option("--n", "count", type=click.IntRange(min=1), default=None, metavar="N",
              help="Generate N clips of a motion set (synth-SEED-00000.bvh ...) instead of the 8 built-in clips.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True, help="Motion set seed (with --n).")
@click.option("--start", type=click.IntRange(min=0), default=0, show_default=True, help="First clip index (with --n).")
@click.option("--workers", type=click.IntRange(min=1), default=1, show_default=True, help="Processes (with --n; same bytes).")
def synth(out_dir: str, count: int | None, seed: int, start: int, workers: int) -> None:  # fmt: skip
    """Write the built-in procedural clips (walk, run, jump, ...) as BVH into OUT, or with
    --n N the clips START .. START+N-1 of generated motion set SEED (docs/motion.md, 'Generated motion sets')."""
    import time

    if count is None:
        from mocagen.motion.synth import write_synth_clips

        for path in write_synth_clips(out_dir):
            click.echo(str(path))
        return
    from mocagen.motion.synth import write_generated

    t0 = time.perf_counter()
    paths = write_generated(out_dir, count, seed, start, workers)
    click.echo(f"{len(paths)} clips of set {seed} ({paths[0].name} .. {paths[-1].name}) -> {out_dir} "
               f"in {time.perf_counter() - t0:.1f} s")  # fmt: skip


def _source_files(spec: str) -> tuple[str, list[str]]:
    """``[LABEL=]GLOB`` or ``[LABEL=]builtin:synth:N[:SEED]`` -> (label, sorted files)."""
    import glob
    import os

    label, _, pattern = spec.rpartition("=") if "=" in spec.split("/")[0] else ("", "", spec)
    if pattern.startswith("builtin:synth:"):
        from mocagen.pipeline.inputs import generated_motions

        files = [str(p) for p in generated_motions(pattern, "motions stats")[1]]
    else:
        from mocagen.pipeline.inputs import MOTION_SUFFIXES

        path = os.path.expanduser(pattern)
        if os.path.isdir(path):
            path = os.path.join(path, "**", "*")
        files = sorted(p for p in glob.glob(path, recursive=True)
                       if os.path.isfile(p) and p.lower().endswith(MOTION_SUFFIXES))  # fmt: skip
    return label or pattern, files


@motions.command("stats")
@click.argument("sources", nargs=-1, required=True, metavar="[LABEL=]SRC...")
@click.option("--out", "out_path", required=True, type=click.Path(dir_okay=False), help="The sheet (.png).")
@click.option("--max-clips", type=click.IntRange(min=1), default=200, show_default=True, help="Clips per source, evenly spaced.")
@_template_option
@click.option("--json", "as_json", is_flag=True, help="One JSON document: the per-source numbers.")
def stats(sources: tuple[str, ...], out_path: str, max_clips: int, template_path: str | None, as_json: bool) -> None:
    """How SOURCES cover pose space: per body-23 joint the rotation-angle histogram, a PCA
    embedding of body-23 rotations, pelvis heights, root speeds and clip lengths, on one
    PNG sheet (docs/retarget.md, 'Motion statistics'). A SRC is a glob, a folder or builtin:synth:N:SEED,
    optionally LABEL=SRC; clips go through the clip cache ($MOCAGEN_CACHE/clips)."""
    import json

    import numpy as np

    from mocagen.retarget.stats import draw_sheet, source_stats

    template = _template(template_path)
    rest = np.asarray(template.rest_joints(None))
    results = []
    for spec in sources:
        label, files = _source_files(spec)
        if not files:
            click.echo(f"error: motions stats: {spec}: expected motion files (.bvh, .fbx, .npz), found none", err=True)
            sys.exit(2)
        picked = [files[int(i)] for i in np.unique(np.linspace(0, len(files) - 1, min(max_clips, len(files))).astype(int))]
        clips, failures = [], []
        for i, path in enumerate(picked):
            click.echo(f"\r{label}: {i + 1}/{len(picked)} clips", err=True, nl=False)
            try:
                clips.append(_finite_clip(path, template))
            except MocagenError as exc:
                failures.append((path, str(exc)))
        click.echo("", err=True)
        for _, reason in failures:
            click.echo(f"skipped: {reason}", err=True)
        results.append(source_stats(label, clips, rest, failures))
    if not any(len(s.clip_seconds) for s in results):
        click.echo("error: motions stats: no clip of any source could be read", err=True)
        sys.exit(2)
    draw_sheet(results, out_path)
    summaries = [s.summary() for s in results]
    if as_json:
        click.echo(json.dumps({"out": out_path, "sources": summaries}))
        return
    click.echo(f"{'source':24s} {'clips':>6s} {'failed':>6s} {'median s':>8s} {'total s':>8s} {'pelvis m p5-p95':>16s} {'speed m/s p50-p95':>18s}")
    for s in summaries:
        h, v = s["pelvis_height_m_p5_p95"], s["speed_mps_p50_p95"]
        click.echo(f"{str(s['source'])[:24]:24s} {s['clips']:6d} {s['failed']:6d} {s['seconds_median']:8.1f} "
                   f"{s['seconds_total']:8.0f} {h[0]:7.2f}-{h[1]:<8.2f} {v[0]:8.2f}-{v[1]:<9.2f}")  # type: ignore[index]  # fmt: skip
    click.echo(f"-> {out_path}")
