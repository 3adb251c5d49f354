"""``mocagen bench motion``: reader speed on the largest shared BVH and FBX files,
plus a 4,511-frame x 31-joint CMU-style BVH (01_01's rows repeated), the size of the
largest CMU file."""

from __future__ import annotations

import json
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

import mocagen
from mocagen.files import write_atomic

DEFAULT_CORPUS = Path(mocagen.__file__).resolve().parents[2] / "shared" / "data" / "motion"
CMU_FRAMES = 4511


def _time(fn: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    """Median wall seconds of ``repeats`` calls and the last result."""
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def _largest(corpus: Path, pattern: str) -> Path | None:
    files = [p for p in corpus.glob(pattern) if "expected_failure" not in p.parts]
    return max(files, key=lambda p: p.stat().st_size) if files else None


def _row(name: str, path: Path, repeats: int) -> dict[str, Any]:
    from mocagen.motion import load_motion

    seconds, clip = _time(lambda: load_motion(path), repeats)
    return {
        "case": name,
        "file": str(path),
        "bytes": path.stat().st_size,
        "frames": clip.num_frames,
        "joints": clip.num_joints,
        "seconds": round(seconds, 4),
        "ms_per_frame": round(1000 * seconds / clip.num_frames, 4),
        "repeats": repeats,
    }


def _cmu_long(src: Path, out: Path) -> Path:
    """Write a CMU_FRAMES-frame copy of ``src`` (rows cycled) to ``out``."""
    text = src.read_text()
    head, _, rest = text.partition("Frame Time:")
    time_line, _, body = rest.partition("\n")
    rows = [r for r in body.splitlines() if r.strip()]
    rows = [rows[k % len(rows)] for k in range(CMU_FRAMES)]
    head = head.rsplit("Frames:", 1)[0] + f"Frames: {CMU_FRAMES}\n"
    write_atomic(out, head + "Frame Time:" + time_line + "\n" + "\n".join(rows) + "\n")
    return out


def run_bench(corpus: Path, repeats: int) -> list[dict[str, Any]]:
    rows = []
    bvh = _largest(corpus, "bvh/**/*.bvh")
    if bvh is not None:
        rows.append(_row("largest BVH", bvh, repeats))
    cmu = corpus / "bvh" / "cmu_mb" / "01_01.bvh"
    if cmu.is_file():
        with tempfile.TemporaryDirectory() as tmp:
            rows.append(_row(f"CMU {CMU_FRAMES} frames", _cmu_long(cmu, Path(tmp) / "cmu_long.bvh"), repeats))
    fbx = _largest(corpus, "fbx/**/*.fbx")
    if fbx is not None:
        rows.append(_row("largest FBX", fbx, max(1, repeats // 2)))
    return rows


@click.command("motion")
@click.option("--corpus", type=click.Path(file_okay=False, path_type=Path), default=DEFAULT_CORPUS,
              show_default=True, help="Motion corpus (MANIFEST.md layout).")  # fmt: skip
@click.option("--repeats", type=click.IntRange(1, 50), default=5, show_default=True)
@click.option("--json", "as_json", is_flag=True, help="Print the rows as JSON.")
def bench(corpus: Path, repeats: int, as_json: bool) -> None:
    """Parse time (whole file and per frame) of the motion readers."""
    if not corpus.is_dir():
        raise click.ClickException(f"{corpus}: motion corpus not found (give --corpus DIR)")
    from mocagen.report.jsonout import JsonOutput

    with JsonOutput(as_json):  # library prints go to stderr
        rows = run_bench(corpus, repeats)
    if as_json:
        click.echo(json.dumps(rows, indent=2))
        return
    for r in rows:
        click.echo(f"{r['case']:<18} {Path(r['file']).name:<24} {r['frames']:>5} frames x {r['joints']:>2} joints: "
                   f"{1000 * r['seconds']:8.1f} ms/file  {r['ms_per_frame']:.4f} ms/frame")  # fmt: skip
