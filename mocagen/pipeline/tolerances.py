"""Joint depth tolerances (``mocagen.render.groundtruth``) of the identities a plan
renders: computed once per build, in parallel, and cached in ``OUT/inputs``."""

from __future__ import annotations

import hashlib
import io
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mocagen.files import write_atomic
from mocagen.pipeline.executors import run_local, run_serial
from mocagen.pipeline.worker import worker_template

if TYPE_CHECKING:
    from mocagen.pipeline.plan import BuildPlan


def plan_tolerances(plan: BuildPlan, workers: int, write_cache: bool = True) -> np.ndarray:
    """(N, 58) joint depth tolerances of the identities the plan renders (0 for the others),
    cached in ``OUT/inputs`` (a resumed MOCA-size build skips ~1 CPU-minute); the cache is
    read, not written, with ``write_cache=False`` (``--dry-run``)."""
    used = sorted({c.identity_index for s in plan.shards for c in s.clips})
    key = hashlib.sha256(plan.template_hash.encode() + np.asarray(used, np.int64).tobytes()
                         + np.ascontiguousarray(plan.betas, np.float32).tobytes()).hexdigest()[:16]  # fmt: skip
    cache = Path(plan.recipe.output.dir).resolve() / "inputs" / f"tolerances-{key}.npy"
    try:
        cached = np.load(cache, allow_pickle=False)
        if cached.shape == (len(plan.identity_ids), 58) and np.isfinite(cached).all():
            return np.asarray(cached, np.float64)
    except (OSError, ValueError):
        pass  # absent or damaged: computed again
    chunks = [used[i : i + 32] for i in range(0, len(used), 32)]
    args = [(plan.template_path, plan.template_hash, plan.betas[c]) for c in chunks]
    runner = run_local(identity_tolerances, args, workers, ordered=True) if len(chunks) > 2 and workers > 1 else run_serial(identity_tolerances, args)
    out = np.zeros((len(plan.identity_ids), 58))
    for chunk, tol in zip(chunks, runner, strict=True):
        out[chunk] = tol
    if not write_cache:
        return out
    try:
        buf = io.BytesIO()
        np.save(buf, out, allow_pickle=False)
        cache.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(cache, buf.getvalue())
    except OSError:
        pass  # a read-only or full disk only costs the cache
    return out


def identity_tolerances(args: tuple[str, str, np.ndarray]) -> np.ndarray:
    """(n, 58) joint depth tolerances of (template path, hash, betas (n, 50))."""
    from mocagen.render.frames import identity_tolerance

    path, digest, betas = args
    template = worker_template(path, digest)
    return np.stack([identity_tolerance(template, b) for b in betas]) if len(betas) else np.zeros((0, 58))
