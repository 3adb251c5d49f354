"""Running shard jobs: serially, on local joblib processes, or on a Dask cluster.

Each backend yields job results as they complete; the shards themselves do not
depend on which worker ran them or in which order (``mocagen.pipeline.progress``
shows how far they are).
"""

from __future__ import annotations

import contextlib
import logging
import os
import socket
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from mocagen.errors import DependencyError, MocagenError, RecipeError, sigint_held
from mocagen.pipeline.shard_job import ShardTask, run_shard_task
from mocagen.recipe.load import scheduler_address


def effective_workers(workers: int) -> int:
    return workers if workers > 0 else (os.cpu_count() or 1)


def run_serial(fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[Any]:
    for item in items:
        yield fn(item)


def run_local(fn: Callable[[Any], Any], items: list[Any], workers: int, ordered: bool = False) -> Iterator[Any]:
    """joblib (loky) processes; a process keeps its GL context between jobs. Results come
    as they finish, or in input order with ``ordered``."""
    if workers <= 1 or len(items) <= 1:
        yield from run_serial(fn, items)
        return
    from joblib import Parallel, delayed

    _mute_resource_tracker()
    parallel = Parallel(n_jobs=min(workers, len(items)), backend="loky",
                        return_as="generator" if ordered else "generator_unordered")
    with _starting_workers():
        results = parallel(delayed(fn)(item) for item in items)  # starts the workers
    yield from results


@contextlib.contextmanager
def _starting_workers() -> Iterator[None]:
    """``sigint_held`` for starting loky or distributed workers. multiprocessing's resource
    tracker, which both start with their first worker, unblocks SIGINT in the thread that
    starts it, so it is started first."""
    from multiprocessing import resource_tracker

    resource_tracker.ensure_running()
    with sigint_held():
        yield


class SchedulerError(MocagenError):
    """The dask scheduler cannot be reached, or the connection to it was lost."""


CONNECT_TIMEOUT_S = 5.0


def check_scheduler(scheduler: str, timeout_s: float = CONNECT_TIMEOUT_S, where: str = "parallel.scheduler") -> None:
    """A TCP connect to ``scheduler`` (tcp://HOST:PORT) within ``timeout_s``, else one
    SchedulerError line (distributed itself retries for its whole timeout). ``where`` names the
    setting in a malformed-address error (``RECIPE: parallel.scheduler (--scheduler)``)."""
    address = scheduler_address(scheduler)
    if address is None:
        raise RecipeError(f"{where}: expected tcp://HOST:PORT, found {scheduler!r}")
    host, port = address
    try:
        socket.create_connection((host, port), timeout=timeout_s).close()
    except OSError as exc:
        reason = "timed out" if isinstance(exc, TimeoutError) else (exc.strerror or str(exc))
        raise SchedulerError(f"{scheduler}: cannot reach the dask scheduler ({reason}); start it "
                             f"(dask scheduler --port {port}) or fix --scheduler / parallel.scheduler") from None


@contextlib.contextmanager
def _quiet_distributed() -> Iterator[None]:
    """distributed logs every lost connection with tracebacks; we report one line instead
    (its logs stay on with --debug)."""
    if _debug():
        yield
        return
    names = ["distributed"] + [n for n in logging.root.manager.loggerDict if n.startswith("distributed.")]
    saved = {n: logging.getLogger(n).level for n in names}
    for n in names:
        logging.getLogger(n).setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        for n, level in saved.items():
            logging.getLogger(n).setLevel(level)


def _debug() -> bool:
    return logging.getLogger().isEnabledFor(logging.DEBUG)


def _mute_resource_tracker() -> None:
    """loky's resource tracker (a process started with the first workers) warns about the
    semaphores of workers joblib killed after a failed job; the job's error is the message."""
    rule = "ignore:resource_tracker:UserWarning"
    current = os.environ.get("PYTHONWARNINGS", "")
    if rule not in current:
        os.environ["PYTHONWARNINGS"] = f"{current},{rule}" if current else rule


def run_dask(fn: Callable[[Any], Any], items: list[Any], scheduler: str | None, workers: int) -> Iterator[Any]:
    """dask.distributed: ``scheduler`` tcp://HOST:PORT, or a LocalCluster of ``workers`` processes.
    An unreachable or lost scheduler is one SchedulerError line (within ~5 s)."""
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError as exc:
        raise DependencyError(f"parallel.backend: dask needs dask.distributed ({exc}); pip install 'mocagen[dist]'") from exc
    from concurrent.futures import CancelledError

    where = scheduler or "the dask LocalCluster"
    with _quiet_distributed():
        cluster = None
        if scheduler:
            check_scheduler(scheduler)
            try:
                client = Client(scheduler, timeout=f"{int(2 * CONNECT_TIMEOUT_S)}s")
            except (OSError, TimeoutError) as exc:
                raise SchedulerError(f"{scheduler}: cannot connect to the dask scheduler ({exc})") from None
        else:
            with _starting_workers():  # its loop thread starts (and restarts) the worker processes
                cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                       dashboard_address=None, host="127.0.0.1",
                                       silence_logs=False if _debug() else logging.CRITICAL)
            client = Client(cluster)
        try:
            futures = client.map(fn, items, pure=False)
            for fut in as_completed(futures):
                try:
                    result = fut.result()
                except Exception as exc:
                    if fut.status == "error" and not isinstance(exc, CancelledError):
                        raise  # the task itself failed: its own error
                    raise SchedulerError(f"{where}: lost the dask scheduler ({type(exc).__name__}: "
                                         f"{str(exc).splitlines()[0] if str(exc) else 'no reason given'}); "
                                         "rerun the same command to resume") from None
                yield result
        finally:
            with contextlib.suppress(Exception):
                client.close(timeout=2)
            if cluster is not None:
                with contextlib.suppress(Exception):
                    cluster.close()


def run_tasks(tasks: list[ShardTask], backend: str, workers: int, scheduler: str | None) -> Iterator[dict[str, Any]]:
    """Run shard jobs, biggest first, yielding their results as they finish."""
    order = sorted(tasks, key=lambda t: -t.planned_frames)
    if backend == "dask" or scheduler:
        yield from run_dask(run_shard_task, order, scheduler, effective_workers(workers))
    elif backend == "serial":
        yield from run_serial(run_shard_task, order)
    else:
        yield from run_local(run_shard_task, order, effective_workers(workers))
