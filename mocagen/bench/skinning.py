"""``mocagen bench skinning``: FK + LBS cost per frame (one frame, 100-frame batches) of a
shaped body, and the once-per-identity cost of shaping it."""

from __future__ import annotations

import json
import time

import click
import numpy as np


def run(repeats: int = 20) -> dict[str, float]:
    from mocagen.body.lbs import ShapedBody
    from mocagen.body.template import load_template

    t = load_template()
    rng = np.random.default_rng(0)
    beta = rng.normal(size=50)
    one = rng.normal(0, 0.3, (1, 58, 3))
    batch = rng.normal(0, 0.3, (100, 58, 3))
    ShapedBody(t, beta)  # warm the template's cached joint shape directions
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        body = ShapedBody(t, beta)
        times.append(time.perf_counter() - t0)
    out: dict[str, float] = {"vertices": float(t.num_vertices), "shape_ms": 1000.0 * float(np.median(times))}
    for name, theta, reps in (("one_frame", one, repeats * 5), ("batch_100", batch, repeats)):
        times = []
        for _ in range(reps):
            t0 = time.perf_counter()
            body.pose(theta)
            times.append(time.perf_counter() - t0)
        out[f"{name}_ms_per_frame"] = 1000.0 * float(np.median(times)) / theta.shape[0]
    return out


@click.command("skinning")
@click.option("--json", "as_json", is_flag=True)
@click.option("--repeats", type=click.IntRange(min=1), default=20, show_default=True)
def bench(as_json: bool = False, repeats: int = 20) -> None:
    """FK + linear blend skinning of the template: ms per frame."""
    from mocagen.report.jsonout import JsonOutput

    with JsonOutput(as_json):  # library prints go to stderr
        res = run(repeats)
    if as_json:
        click.echo(json.dumps(res))
    else:
        click.echo(f"skinning {int(res['vertices'])} vertices, 58 joints: "
                   f"{res['one_frame_ms_per_frame']:.3f} ms/frame (1 frame), "
                   f"{res['batch_100_ms_per_frame']:.3f} ms/frame (batches of 100); "
                   f"shaping a body (once per identity) {res['shape_ms']:.1f} ms")  # fmt: skip
