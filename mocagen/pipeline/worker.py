"""The state of one worker process (a joblib process, a Dask worker, or the driver
itself for serial work): its template, loaded once, its render setup, its memory."""

from __future__ import annotations

import os
import resource
from typing import Any

from mocagen.errors import TemplateError

_TEMPLATES: dict[str, Any] = {}


def worker_template(path: str, expected_hash: str) -> Any:
    """The process's template (loaded once); TemplateError if it is not the planned one."""
    if path not in _TEMPLATES:
        from mocagen.body.template import load_template

        _TEMPLATES[path] = load_template(path)
    t = _TEMPLATES[path]
    if t.content_hash != expected_hash:
        raise TemplateError(f"{path}: template hash {t.content_hash[:12]} differs from the plan's {expected_hash[:12]}; "
                            "every worker must see the same template file")
    return t


def prepare_render_worker(parallel: Any) -> None:
    """Render-worker setup of mocagen.render (malloc tuning; LP_NUM_THREADS=0 when the
    workers fill the machine's cores) for the recipe's ``parallel`` section. Dask workers
    are assumed to fill their machine."""
    from mocagen.render.platforms import prepare_worker  # no GL is loaded by this import

    r = parallel
    cores = os.cpu_count() or 1
    busy = cores if (r.backend == "dask" or r.scheduler) else (r.workers or cores)
    prepare_worker(busy)


def rss_mb() -> float:
    """Resident memory of this process now, MB (VmRSS; ru_maxrss would include a forked
    parent's peak, e.g. a driver that had anny loaded)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return round(int(line.split()[1]) / 1024.0, 1)
    except OSError:
        pass
    return round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1)
