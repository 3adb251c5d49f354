"""``mocagen bench timeline OUT``: frames/s against time of a build, from its
``build_timeline.csv`` (every run of the build appends to it: a killed and resumed
build shows both runs and the gap between them)."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import click

from mocagen.errors import ShardError
from mocagen.pipeline import TIMELINE_NAME
from mocagen.report.options import FiniteRange


def read_timeline(path: Path) -> list[tuple[float, int, int]]:
    """(unix time, driver pid, frames rendered by that run) rows; ShardError when unreadable."""
    try:
        with open(path, newline="") as fh:
            rows = [(float(r["unix_s"]), int(r["pid"]), int(r["frames_rendered"])) for r in csv.DictReader(fh)]
    except (OSError, KeyError, ValueError, TypeError) as exc:
        raise ShardError(f"{path}: expected the build timeline (unix_s,pid,frames_done,frames_rendered), "
                         f"found {type(exc).__name__}: {exc}") from exc
    return sorted(rows)


def rates(rows: list[tuple[float, int, int]], bin_s: float) -> list[dict[str, Any]]:
    """Frames/s in bins of ``bin_s`` from the first sample: each pair of consecutive samples
    of one run spreads its rendered frames evenly over its interval."""
    if not rows:
        return []
    t0 = rows[0][0]
    n = int((rows[-1][0] - t0) // bin_s) + 1
    frames = [0.0] * n
    runs: list[set[int]] = [set() for _ in range(n)]
    for (ta, pa, fa), (tb, pb, fb) in zip(rows, rows[1:], strict=False):
        if pa != pb or tb <= ta:
            continue
        rate = (fb - fa) / (tb - ta)
        k = int((ta - t0) // bin_s)
        while k < n and t0 + k * bin_s < tb:
            lo, hi = max(ta, t0 + k * bin_s), min(tb, t0 + (k + 1) * bin_s)
            frames[k] += rate * max(hi - lo, 0.0)
            runs[k].add(pa)
            k += 1
    return [{"start_min": round(k * bin_s / 60, 2), "frames_per_s": round(frames[k] / bin_s, 1),
             "runs": sorted(runs[k])} for k in range(n)]  # fmt: skip


@click.command("timeline")
@click.argument("out_dir", type=click.Path(file_okay=False))
@click.option("--bin", "bin_s", default=300.0, show_default=True, type=FiniteRange(10, 86400), help="Seconds a bin.")
@click.option("--json", "as_json", is_flag=True, help="Print the bins as JSON.")
def bench(out_dir: str, bin_s: float, as_json: bool) -> None:
    """Frames/s against time of the build in OUT_DIR (from its build_timeline.csv)."""
    rows = read_timeline(Path(out_dir) / TIMELINE_NAME)
    bins = rates(rows, bin_s)
    if as_json:
        click.echo(json.dumps({"bin_s": bin_s, "bins": bins}, indent=1))
        return
    top = max((b["frames_per_s"] for b in bins), default=0.0) or 1.0
    pids = sorted({p for _, p, _ in rows}, key=lambda p: next(t for t, q, _ in rows if q == p))
    click.echo(f"{'minute':>7} {'frames/s':>9}  (runs: {', '.join(f'{i + 1} = pid {p}' for i, p in enumerate(pids))})")
    for b in bins:
        tag = ",".join(str(pids.index(p) + 1) for p in b["runs"]) or "-"
        click.echo(f"{b['start_min']:7.1f} {b['frames_per_s']:9.1f}  {'#' * round(40 * b['frames_per_s'] / top):<40} {tag}")
