"""Where a sweep's chunks run: in this process, or on a Dask cluster.

Both backends run the same :func:`run_chunk` on the same :class:`Task` objects, so a
sample's result does not depend on the backend, the chunking or the number of workers.

On Dask a task is a chunk of about a second of compute (tiny tasks drown the scheduler,
whose overhead is some milliseconds per task). A worker process that dies loses only the
chunk it was flying: the scheduler hands it to another worker. Such chunks, and those
rerun after an exception (``retries``), are reported as retried; the count comes from
the scheduler's own bookkeeping of each task (``suspicious``: workers that died while
running it; ``retries`` left).
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Sequence

from ._sweep_run import ChunkResult, Task, run_chunk

__all__ = ["QUIET_WORKERS", "run_tasks", "describe_scheduler", "stop_workers", "sweep_cluster"]

_EXTRA = "pip install 'rotoropt[sweep]'"


def describe_scheduler(scheduler) -> str:
    """A short text for the result's attributes."""
    if scheduler is None:
        return "in-process"
    if isinstance(scheduler, str):
        return "dask LocalCluster" if scheduler == "dask" else f"dask {scheduler}"
    return f"dask {type(scheduler).__name__}"


def _progress_bar(total: int, enabled: bool):
    if not enabled:
        return None
    try:
        from tqdm import tqdm
    except ImportError as error:  # pragma: no cover - the sweep extra installs tqdm
        raise ImportError(f"progress=True needs tqdm: {_EXTRA}") from error
    return tqdm(total=total, unit="flight", file=sys.stderr, desc="sweep")


def run_tasks(
    tasks: Sequence[Task],
    on_result: Callable[[ChunkResult, bool], None],
    *,
    scheduler=None,
    workers: int | None = None,
    retries: int = 2,
    progress: bool = False,
) -> None:
    """Run every task, calling ``on_result(result, retried)`` as each chunk finishes.

    ``scheduler``: ``None`` (in this process), ``"dask"`` (a new ``LocalCluster`` of
    ``workers`` single-threaded worker processes, closed at the end), a scheduler address
    (``"tcp://host:8786"``), or a ``distributed.Client``.
    """
    bar = _progress_bar(sum(len(t.samples) for t in tasks), progress)
    try:
        if scheduler is None:
            for task in tasks:
                on_result(run_chunk(task), False)
                if bar is not None:
                    bar.update(len(task.samples))
        else:
            _run_dask(tasks, on_result, scheduler, workers, retries, bar)
    finally:
        if bar is not None:
            bar.close()


QUIET_WORKERS = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.admin.system-monitor.gil.enabled": False,
    "distributed.worker.memory.monitor-interval": "1s",
}
"""Dask settings of :func:`sweep_cluster`: the workers' background threads off or slowed.

A chunk releases the GIL while CasADi flies it, and Dask's defaults use that time: the
statistical profiler walks every thread's stack each 10 ms, the event loop ticks every
20 ms, the memory and system monitors poll every 0.1 and 0.5 s. Measured per chunk of
100 one-second PID flights (0.55-0.7 s of CPU; a 1-worker cluster on the shared 2-core
machine; CPU time of the worker's other threads): 105-135 ms with the defaults, 40-65 ms
without the profiler, 7-9 ms with these settings. With one worker per core that CPU is
taken from the chunks."""


def sweep_cluster(workers: int, *, quiet: bool = True):
    """A ``LocalCluster`` of ``workers`` single-threaded worker processes for sweeps.

    One thread per worker process: a chunk is single-threaded (CasADi ``map`` without
    threads, one BLAS thread), so a process per core uses the cores without the GIL. The
    workers start without Dask's ``MALLOC_TRIM_THRESHOLD_=65536``: with it glibc hands
    every large numpy buffer back to the OS at once, and the chunks (which allocate tens
    of MB per call) ran 20-25 % slower than in this process (measured, docs/sweeps.md).
    Their background threads are slowed (:data:`QUIET_WORKERS`) unless ``quiet`` is
    False (Dask's defaults, for comparison).
    """
    import dask
    from distributed import LocalCluster

    environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}))
    environ.pop("MALLOC_TRIM_THRESHOLD_", None)
    settings = {"distributed.nanny.pre-spawn-environ": environ, **(QUIET_WORKERS if quiet else {})}
    with dask.config.set(settings):
        return LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
        )


def stop_workers(client, timeout: float = 10.0) -> None:
    """Retire a LocalCluster's workers before its scheduler closes.

    Closing a cluster stops the scheduler while the worker processes still run, and a
    worker whose heartbeat finds the scheduler gone logs a traceback on stderr. Scaling to
    zero first and waiting until the scheduler has no workers left avoids that.

    Parameters
    ----------
    client : distributed.Client
        A client of the cluster (``client.cluster`` must be the cluster object, as for a
        ``LocalCluster`` started in this process); a client of a remote scheduler is left
        alone.
    timeout : float
        Wait at most this long (s) for the workers to leave.
    """
    cluster = client.cluster
    if cluster is None:
        return
    cluster.scale(0)
    deadline = time.monotonic() + timeout
    while client.scheduler_info()["workers"] and time.monotonic() < deadline:
        time.sleep(0.05)


def _client(scheduler, workers: int | None):
    """``(client, owned)``: the Client to use and whether this call must close it."""
    try:
        from distributed import Client
    except ImportError as error:
        raise ImportError(f"scheduler={scheduler!r} needs dask.distributed: {_EXTRA}") from error
    if isinstance(scheduler, Client):
        return scheduler, False
    if scheduler == "dask":
        n = workers if workers is not None else (os.cpu_count() or 1)
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ValueError(f"workers = {workers!r}: must be an integer >= 1")
        return Client(sweep_cluster(n)), True
    if isinstance(scheduler, str):
        return Client(scheduler), True
    raise ValueError(
        f"scheduler = {scheduler!r}: use None (in-process), 'dask' (a LocalCluster), a "
        "scheduler address or a distributed.Client"
    )


def _attempts(dask_scheduler, keys, retries):
    """On the scheduler: whether each task ran more than once (died worker or retry)."""
    out = {}
    for key in keys:
        ts = dask_scheduler.tasks.get(key)
        out[key] = ts is not None and (ts.suspicious > 0 or ts.retries < retries)
    return out


def _run_dask(tasks, on_result, scheduler, workers, retries, bar) -> None:
    from distributed import as_completed

    client, owned = _client(scheduler, workers)
    try:
        futures = client.map(run_chunk, list(tasks), pure=False, retries=retries)
        for future in as_completed(futures):
            result = future.result()
            retried = client.run_on_scheduler(_attempts, keys=[future.key], retries=retries)
            on_result(result, bool(retried[future.key]))
            future.release()  # results go to the caller or the store, not the cluster
            if bar is not None:
                bar.update(len(result.samples))
    finally:
        if owned:
            cluster = client.cluster
            stop_workers(client)
            client.close()
            if cluster is not None:
                cluster.close()
