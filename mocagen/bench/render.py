"""``mocagen bench render [--json]``: IUV rasterization speed.

Frames/s for 1 and 2 processes at each size, the 1-process time split into
upload / draw / readback (pipeline synchronised between stages, so the split sums to
more than the unsplit frame time), and the same frames through pyrender's
OffscreenRenderer (4x MSAA, previews only) for comparison. Each measurement runs in
a fresh spawned process (its own GL context, as a build worker has).

The mesh is the body template when one is cached, else a synthetic capsule with
about as many triangles (27.4k).
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import time
from typing import Any

import click
import numpy as np

from mocagen.geometry.projection import frame_camera, make_camera

_SYNTH_COUNT = 117  # capsule segments: 2 * 117^2 ~ 27.4k triangles


def _mesh(source: str) -> dict[str, np.ndarray]:
    """faces / face_parts / corner_uv / vertices of the template or a synthetic capsule."""
    if source != "synthetic":
        from mocagen.body.template import load_template

        t = load_template(None if source == "template" else source)
        return {"vertices": t.vertices, "faces": t.faces, "face_parts": t.face_parts, "corner_uv": t.corner_uv}
    import trimesh

    cap = trimesh.creation.capsule(height=1.4, radius=0.22, count=[_SYNTH_COUNT, _SYNTH_COUNT])
    v = np.asarray(cap.vertices, np.float64)[:, [0, 2, 1]] * [1.0, 1.0, -1.0] + [0.0, 0.92, 0.0]  # Z-up -> Y-up
    f = np.asarray(cap.faces)
    centre = v[f].mean(1)
    parts = 1 + np.clip(((centre[:, 1] / 1.9) * 12).astype(int), 0, 11) * 2 + (centre[:, 2] < 0)
    corner = v[f]
    uv = np.clip(np.stack([(corner[..., 0] + 0.25) * 2, (corner[..., 1] % 0.16) / 0.16], -1), 0, 1)
    return {"vertices": v.astype(np.float32), "faces": f.astype(np.int32), "face_parts": parts.astype(np.uint8),
            "corner_uv": uv.astype(np.float32)}  # fmt: skip


def _poses(vertices: np.ndarray, n: int = 16) -> list[np.ndarray]:
    """n copies of the body turned about Y (so every frame uploads new positions)."""
    out = []
    for k in range(n):
        a = 2 * np.pi * k / n
        R = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
        out.append((vertices @ R.T).astype(np.float32))
    return out


def _worker(
    source: str, size: int, frames: int, split: bool, barrier: Any = None, procs: int = 1, batch: bool = False
) -> dict[str, Any]:
    from mocagen.render.iuv import IUVRenderer
    from mocagen.render.platforms import prepare_worker

    prepare_worker(procs)

    mesh = _mesh(source)
    poses = _poses(mesh["vertices"])
    cams = [frame_camera(make_camera(30, 10, 4.0, 45, out_size=size), p[:10], p, out_size=size) for p in poses]
    r = IUVRenderer(mesh, size, size, channels=("iuv", "depth"))
    for k in range(10):  # warm up: shader compile, first allocations
        r.render_frame(poses[k % 16], cams[k % 16])
    if barrier is not None:
        barrier.wait()
    timings: dict[str, float] | None = {} if split else None
    c0 = time.process_time()  # all threads of this process: llvmpipe's too
    t0 = time.perf_counter()
    if batch:
        stacked = np.stack(poses)
        for _ in range(max(1, frames // 16)):
            r.render_batch(stacked, cams)
        frames = max(1, frames // 16) * 16
    else:
        for k in range(frames):
            r.render_frame(poses[k % 16], cams[k % 16], timings)
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    out: dict[str, Any] = {"wall_s": wall, "frames": frames, "cpu_ms_per_frame": 1000 * cpu / frames}
    out.update({f"{k}_ms": 1000 * v / frames for k, v in (timings or {}).items()})
    out["platform"] = r.context.name
    out["in_flight"] = r.in_flight
    out["LP_NUM_THREADS"] = os.environ.get("LP_NUM_THREADS")
    return out


def _pyrender_worker(source: str, size: int, frames: int) -> dict[str, Any]:
    try:
        return _pyrender_frames(source, size, frames)
    except Exception as exc:  # pyrender is optional and fragile headless: report, do not fail
        return {"error": f"{type(exc).__name__}: {exc}"}


def _pyrender_frames(source: str, size: int, frames: int) -> dict[str, Any]:
    # pyrender 0.1.18's EGL path calls eglGetDisplay(EGL_DEFAULT_DISPLAY), which fails on
    # headless Mesa (EGL_NOT_INITIALIZED): its OSMesa path works.
    os.environ["PYOPENGL_PLATFORM"] = os.environ.get("MOCAGEN_BENCH_PYRENDER_PLATFORM", "osmesa")
    import pyrender

    mesh = _mesh(source)
    poses = _poses(mesh["vertices"])
    cams = [frame_camera(make_camera(30, 10, 4.0, 45, out_size=size), p[:10], p, out_size=size) for p in poses]
    renderer = pyrender.OffscreenRenderer(size, size)
    scene = pyrender.Scene(bg_color=[0, 0, 0, 0], ambient_light=[1.0, 1.0, 1.0])
    K = cams[0].K
    # pyrender 0.1.18 has no IntrinsicsCamera: same focal length, centred principal point.
    cam = pyrender.PerspectiveCamera(yfov=2 * np.arctan(size / 2 / K[1, 1]), znear=0.05, zfar=100.0)
    flip = np.diag([1.0, -1.0, -1.0, 1.0])  # OpenCV camera -> GL camera
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = cams[0].R.T, -cams[0].R.T @ cams[0].t
    scene.add(cam, pose=pose @ flip)
    node = None
    colors = np.ones((len(mesh["vertices"]), 4), np.float32)

    def one(k: int) -> None:
        nonlocal node
        if node is not None:
            scene.remove_node(node)
        prim = pyrender.Primitive(positions=poses[k % 16], indices=mesh["faces"], color_0=colors)
        node = scene.add(pyrender.Mesh([prim]))
        renderer.render(scene)

    for k in range(5):
        one(k)
    t0 = time.perf_counter()
    for k in range(frames):
        one(k)
    wall = time.perf_counter() - t0
    renderer.delete()
    return {"wall_s": wall, "frames": frames}


def _spawn(fn: Any, args_list: list[tuple]) -> list[dict]:
    ctx = mp.get_context("spawn")
    with ctx.Pool(len(args_list)) as pool:
        return pool.starmap(fn, args_list)


def _parallel(source: str, size: int, frames: int, procs: int) -> dict[str, float]:
    ctx = mp.get_context("spawn")
    with ctx.Manager() as manager:
        barrier = manager.Barrier(procs)
        with ctx.Pool(procs) as pool:
            t0 = time.perf_counter()
            res = pool.starmap(_worker, [(source, size, frames, False, barrier, procs)] * procs)
            total_wall = time.perf_counter() - t0
    slowest = max(r["wall_s"] for r in res)
    return {"procs": procs, "fps": procs * frames / slowest, "fps_per_proc": frames / slowest,
            "ms_per_frame": 1000 * slowest / frames, "pool_wall_s": total_wall, "platform": res[0]["platform"],
            "LP_NUM_THREADS": res[0]["LP_NUM_THREADS"],
            "cpu_ms_per_frame": float(np.mean([r["cpu_ms_per_frame"] for r in res]))}  # fmt: skip


def run_bench(sizes: tuple[int, ...], frames: int, source: str, pyrender_frames: int) -> dict[str, Any]:
    """All measurements as a JSON-able dict."""
    out: dict[str, Any] = {"mesh": source, "frames": frames, "cpus": os.cpu_count(),
                           "LP_NUM_THREADS": os.environ.get("LP_NUM_THREADS"), "sizes": {}}  # fmt: skip
    m = _mesh(source)
    out["triangles"], out["vertices"] = int(len(m["faces"])), int(len(m["vertices"]))
    for size in sizes:
        row: dict[str, Any] = {}
        split = _spawn(_worker, [(source, size, frames, True)])[0]
        row["split_ms"] = {k[:-3]: round(v, 3) for k, v in split.items() if k.endswith("_ms")}
        for procs in (1, 2):
            row[f"{procs}proc"] = _parallel(source, size, frames, procs)
        b = _spawn(_worker, [(source, size, frames, False, None, 1, True)])[0]
        row["1proc_batch"] = {"fps": b["frames"] / b["wall_s"], "ms_per_frame": 1000 * b["wall_s"] / b["frames"],
                              "cpu_ms_per_frame": b["cpu_ms_per_frame"], "in_flight": b["in_flight"]}  # fmt: skip
        if pyrender_frames:
            pr = _spawn(_pyrender_worker, [(source, size, pyrender_frames)])[0]
            row["pyrender"] = pr if "error" in pr else {"fps": pr["frames"] / pr["wall_s"], "ms_per_frame": 1000 * pr["wall_s"] / pr["frames"]}
        out["sizes"][str(size)] = row
    return out


def _print(res: dict[str, Any]) -> None:
    click.echo(f"mesh {res['mesh']}: {res['vertices']} vertices, {res['triangles']} triangles; "
               f"{res['cpus']} CPUs, LP_NUM_THREADS={res['LP_NUM_THREADS']}")  # fmt: skip
    click.echo("(cpu = CPU time of the process, all its threads, per frame: what the frame costs on a busy machine)")
    for size, row in res["sizes"].items():
        s = row["split_ms"]
        click.echo(f"{size}x{size}: 1 proc {row['1proc']['fps']:.0f} fps ({row['1proc']['ms_per_frame']:.2f} ms/frame), "
                   f"cpu {row['1proc']['cpu_ms_per_frame']:.2f} ms; "
                   f"2 procs {row['2proc']['fps']:.0f} fps ({row['2proc']['fps_per_proc']:.0f}/proc, cpu {row['2proc']['cpu_ms_per_frame']:.2f} ms); "
                   f"split upload {s.get('upload', 0):.2f} / draw {s.get('draw', 0):.2f} / readback {s.get('readback', 0):.2f} ms")  # fmt: skip
        click.echo(f"  render_batch (16 frames, {row['1proc_batch']['in_flight']} in flight), 1 proc: {row['1proc_batch']['fps']:.0f} fps")
        pr = row.get("pyrender")
        if pr:
            click.echo(f"  pyrender: {pr['fps']:.0f} fps ({pr['ms_per_frame']:.2f} ms/frame)" if "fps" in pr else f"  pyrender: {pr['error']}")


@click.command("render")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
@click.option("--frames", default=300, show_default=True, help="Frames per measurement and process.")
@click.option("--sizes", default="224,512", show_default=True, help="Comma-separated square sizes.")
@click.option("--mesh", "source", default="auto", show_default=True,
              help="'template' (cached), 'synthetic', a template .npz path, or 'auto'.")  # fmt: skip
@click.option("--pyrender-frames", default=100, show_default=True, help="Frames through pyrender (0: skip).")
def bench(as_json: bool, frames: int, sizes: str, source: str, pyrender_frames: int) -> None:
    """Frames/s of the IUV pass (1 and 2 processes) against pyrender."""
    from mocagen.report.jsonout import JsonOutput

    if source == "auto":
        from mocagen.body.template import default_template_path

        source = "template" if default_template_path().exists() else "synthetic"
    with JsonOutput(as_json):  # library prints (GL, pyrender) go to stderr
        res = run_bench(tuple(int(s) for s in sizes.split(",") if s.strip()), frames, source, pyrender_frames)
    if as_json:
        click.echo(json.dumps(res, indent=1))
    else:
        _print(res)
