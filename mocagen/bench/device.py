"""``mocagen bench device``: the paper-scale figures of one GPU machine, as one JSON document.

* trainer: ResNet-50 at batch 128, 224 px, float32 and the mixed precision ``optim.amp:
  auto`` picks (bf16, or fp16 with a gradient scaler), channels-last: forward,
  forward + backward, a whole ``train_step`` (samples/s), render-and-compare and its share
  (:func:`mocagen.bench.train.run_step_bench`). The paper (V100, batch 128): 15 ms
  forward, ~130 ms backward, ~55 ms of it render-and-compare;
* build: ``mocagen bench build --config 2w-224 --workers 0`` (one worker per CPU) in a
  child process with ``MOCAGEN_GL=egl`` (``MOCAGEN_EGL_DEVICE`` passed on when set, or
  ``--egl-device``), and the GL vendor / renderer that child's context reports.

Without CUDA it runs a reduced version (batch 4, 2 repeats, float32 only) and says so:
``"device": "cpu", "reduced": true, "reason": ...``. Each part runs within its own time
limit; a part that fails records its one-line error and the document is still printed.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from typing import Any

import click

PAPER_V100 = {"batch": 128, "forward_ms": 15, "backward_ms": 130, "render_and_compare_ms": 55}
GL_INFO = "import json; from mocagen.render.platforms import get_context; print(json.dumps(get_context().info()))"


def _child(args: list[str], env: dict[str, str], timeout_s: float) -> Any:
    """Run ``python ARGS`` and parse its stdout as JSON; raises RuntimeError with one line."""
    try:
        res = subprocess.run([sys.executable, *args], env=env, capture_output=True, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired as exc:
        raise RuntimeError(f"timed out after {timeout_s:.0f} s") from exc
    if res.returncode != 0:
        lines = [ln for ln in (res.stderr or res.stdout).strip().splitlines() if ln.strip()]
        raise RuntimeError(f"exit {res.returncode}: {lines[-1] if lines else 'no output'}")
    return json.loads(res.stdout)


def build_figures(egl_device: str | None, repeat: int, timeout_s: float) -> dict[str, Any]:
    """GL context info and ``bench build`` (2w-224 with one worker per CPU) on EGL."""
    env = {**os.environ, "MOCAGEN_GL": "egl"}
    if egl_device is not None:
        env["MOCAGEN_EGL_DEVICE"] = egl_device
    out: dict[str, Any] = {"platform": "egl", "egl_device": env.get("MOCAGEN_EGL_DEVICE"), "workers": os.cpu_count()}
    t0 = time.monotonic()
    try:
        gl = _child(["-c", GL_INFO], env, 60)
        out["gl"] = gl
        out["gl_hardware"] = not any(s in gl.get("renderer", "").lower() for s in ("llvmpipe", "softpipe", "swrast"))
        args = ["-m", "mocagen", "bench", "build", "--json", "--config", "2w-224", "--workers", "0", "--repeat", str(repeat)]
        res = _child(args, env, timeout_s - (time.monotonic() - t0))
        out["result"] = res["results"][0]
    except (RuntimeError, ValueError, KeyError, IndexError) as exc:
        out["error"] = str(exc)
    out["seconds"] = round(time.monotonic() - t0, 1)
    return out


def trainer_figures(device: str, batch: int, repeat: int, amps: list[str]) -> dict[str, Any]:
    from mocagen.bench.train import run_step_bench

    out: dict[str, Any] = {"backbone": "resnet50", "batch": batch, "input_res": 224, "render_res": 56}
    t0 = time.monotonic()
    for amp in amps:
        try:
            out["fp32" if amp == "off" else "amp"] = run_step_bench("resnet50", batch, 224, 56, repeat, device, amp)
        except Exception as exc:  # noqa: BLE001 - e.g. CUDA out of memory: record it, keep the document
            out["fp32" if amp == "off" else "amp"] = {"error": f"{type(exc).__name__}: {str(exc).splitlines()[0]}"}
    out["seconds"] = round(time.monotonic() - t0, 1)
    return out


def run_device_bench(egl_device: str | None = None, force_cpu: bool = False) -> dict[str, Any]:
    from mocagen.errors import require

    torch = require("torch", "train", "mocagen bench device")
    t0 = time.monotonic()
    cuda = torch.cuda.is_available() and not force_cpu
    doc: dict[str, Any] = {"bench": "device", "device": "cuda" if cuda else "cpu", "reduced": not cuda}
    if cuda:
        doc["device_name"] = torch.cuda.get_device_name(0)
    else:
        doc["reason"] = ("forced with --cpu" if force_cpu else "no CUDA device") + (
            ": reduced CPU version (trainer batch 4, 2 repeats, float32 only; build bench once)")
        doc["device_name"] = platform.processor() or platform.machine()
    load_before = os.getloadavg()[0]
    doc.update({"torch": torch.__version__, "cpus": os.cpu_count(), "paper_v100": PAPER_V100})
    if cuda:
        doc["trainer"] = trainer_figures("cuda", 128, 10, ["off", "auto"])
        doc["build"] = build_figures(egl_device, 3, 240)
    else:
        doc["trainer"] = trainer_figures("cpu", 4, 2, ["off"])
        doc["build"] = build_figures(egl_device, 1, 180)
    doc["load_average_1min"] = [round(load_before, 2), round(os.getloadavg()[0], 2)]  # other jobs on the machine
    doc["seconds"] = round(time.monotonic() - t0, 1)
    return doc


@click.command("device")
@click.option("--egl-device", default=None, help="EGL device index for the build bench (sets MOCAGEN_EGL_DEVICE).")
@click.option("--cpu", "force_cpu", is_flag=True, help="The reduced CPU version even when CUDA is available.")
def bench(egl_device: str | None, force_cpu: bool) -> None:
    """Paper-scale trainer samples/s and the EGL build rate on this machine: one JSON document."""
    click.echo(json.dumps(run_device_bench(egl_device, force_cpu), indent=1))
