"""Scaling of Monte-Carlo sweeps: in-process against Dask LocalClusters of 1 and 2 workers.

    python benchmarks/sweep.py [--quick]      # prints the section's markdown

A PID sweep (hummingbird preset, 1 m step, 1 s flights at 1 kHz, mass +-10 %, inertia
+-15 %, kT +-5 %) of 10,000 flights (quick: 400), flown by ``rotoropt.sim.sweep``:

* the sweep in this process (``fly_batch`` on chunks of flights), 1 and 2 CasADi threads;
* the sweep on a LocalCluster of 1 and of 2 single-threaded worker processes, each
  cluster warmed up first (its workers build the Model and load the compiled loop once).

Efficiency: vehicle-steps/s per worker over the in-process rate on one core (the sweep
in this process, 1 thread), measured in the same run so that the load of a shared
machine affects both. Scheduler overhead per chunk: ``(workers * wall - sum of the
chunks' compute time) / chunks``, and the round trip of an empty task.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if __package__ in (None, ""):  # run as a script: make ``benchmarks`` importable
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

import rotoropt  # noqa: E402
from benchmarks.report import Figure, cpu_model  # noqa: E402

__all__ = ["run"]

_VEHICLE = "hummingbird"
_DURATION = 1.0


def _api():
    from rotoropt.sim import Dispersion, SweepCase, sweep

    return Dispersion, SweepCase, sweep


def _noop(x):
    return x


def _worker_rss() -> float:
    import psutil

    return psutil.Process().memory_info().rss


def run(quick: bool = False) -> dict:
    """Measure; ``{"markdown", "figures", "rows"}``."""
    from distributed import Client

    from rotoropt.sim import sweep_cluster

    Dispersion, SweepCase, sweep = _api()
    # Quick: 4 chunks of 20 short flights, to check that the section runs.
    flights, chunk = (80, 20) if quick else (10_000, None)
    reference = rotoropt.references.step((1.0, 0.0, -1.0), start=(0.0, 0.0, -1.0))
    case = SweepCase(_VEHICLE, reference, _DURATION, labels={"vehicle": _VEHICLE})
    dispersion = Dispersion(mass=0.1, inertia=0.15, k_thrust=0.05)
    steps = flights * int(round(_DURATION / 1e-3))
    kwargs = {"samples": flights, "dispersion": dispersion, "chunk": chunk}
    load_start = os.getloadavg()[0]

    # Warm-up in this process: the Model and the compiled loop (on-disk cache).
    sweep([case], samples=10, dispersion=dispersion, threads=1)
    rows, results = {}, {}

    for threads in (1, 2):
        timings = {}
        results[f"in-process {threads}"] = sweep([case], threads=threads, timings=timings, **kwargs)
        rows[f"sweep in-process, {threads} thread{'s' * (threads > 1)}"] = (
            timings["wall"],
            threads,
            timings,
        )
    overheads, startup, memory = {}, {}, {}
    for workers in (1, 2):
        began = time.perf_counter()
        # The cluster sweep(scheduler="dask") starts (no MALLOC_TRIM_THRESHOLD_).
        with sweep_cluster(workers) as cluster, Client(cluster) as client:
            startup[workers] = time.perf_counter() - began
            # Warm-up: one chunk per worker builds its Model and loads the compiled loop.
            sweep([case], samples=2 * workers, chunk=1, dispersion=dispersion, scheduler=client)
            timings = {}
            results[f"dask {workers}"] = sweep([case], scheduler=client, timings=timings, **kwargs)
            rows[f"sweep on LocalCluster, {workers} worker{'s' * (workers > 1)}"] = (
                timings["wall"],
                workers,
                timings,
            )
            overheads[workers] = (workers * timings["wall"] - timings["compute"]) / timings[
                "chunks"
            ]
            began = time.perf_counter()
            client.gather(client.map(_noop, range(200), pure=False))
            overheads[f"empty {workers}"] = (time.perf_counter() - began) / 200
            memory[workers] = max(client.run(_worker_rss).values())
    load_end = os.getloadavg()[0]
    same = all(
        np.array_equal(results["in-process 1"]["rmse"].values, r["rmse"].values)
        for r in results.values()
    )

    base = steps / rows["sweep in-process, 1 thread"][0]
    figures, table = [], []
    for name, (wall, cores, _) in rows.items():
        rate = steps / wall
        efficiency = rate / cores / base
        table.append(
            f"| {name} | {cores} | {wall:.1f} | {rate:,.0f} | {rate / cores:,.0f} | "
            f"{efficiency:.2f} |"
        )
        figures.append(
            Figure("sweeps", f"{flights} x {_VEHICLE} PID, 1 s", name, "vehicle-steps/s",
                   rate, rate, rate, 1)
        )  # fmt: skip
    two = steps / rows["sweep on LocalCluster, 2 workers"][0] / 2 / base
    # On a loaded machine two processes do not get two cores: the same-run ratio to the
    # in-process sweep on 2 threads shows what the cluster itself costs.
    same_cores = (
        rows["sweep in-process, 2 threads"][0] / rows["sweep on LocalCluster, 2 workers"][0]
    )
    chunks = rows["sweep on LocalCluster, 2 workers"][2]["chunks"]
    lines = [
        f"{flights:,} PID flights ({_VEHICLE} preset, 1 m step, 1 s at 1 kHz, BLDC motors, "
        "mass +-10 %, inertia +-15 %, kT +-5 %) flown by `rotoropt.sim.sweep`, metrics only, "
        f"in {chunks} chunks of about a second; {cpu_model()}, {os.cpu_count()} logical cores, "
        f"load average (1 min) {load_start:.2f} at the start and {load_end:.2f} at the end: "
        "the machine is shared with other jobs, so absolute rates move from run to run; the "
        "ratios compare runs made minutes apart in this one process. One run each (a sweep of "
        "10,000 flights is its own average over its chunks). Generated by "
        "`python benchmarks/sweep.py`.",
        "",
        "| backend | cores | wall (s) | vehicle-steps/s | per core | efficiency |",
        "|---|---:|---:|---:|---:|---:|",
        *table,
        "",
        f"Efficiency: vehicle-steps/s per core over the in-process sweep on one core. Goal >= "
        f"0.8 for the 2-worker LocalCluster on >= 10,000 flights: {two:.2f}, "
        f"{'met' if two >= 0.8 and flights >= 10_000 else 'not met'}"
        f"{'' if flights >= 10_000 else ' (quick run: too few flights to judge)'}. "
        f"The 2-worker cluster against the in-process sweep on 2 threads (the same cores, "
        f"the same run): {same_cores:.2f}. Every backend gave the same metrics bit for bit: "
        f"{same}.",
        "",
        f"Scheduler overhead per chunk (workers x wall - compute, over the chunks): "
        f"{1e3 * overheads[1]:.1f} ms with 1 worker, {1e3 * overheads[2]:.1f} ms with 2 "
        f"(includes the result's transfer and the client's bookkeeping; the chunks are "
        f"~{1e3 * rows['sweep on LocalCluster, 1 worker'][2]['compute'] / chunks:.0f} ms). "
        f"An empty task's round trip: {1e3 * overheads['empty 1']:.1f} ms (1 worker), "
        f"{1e3 * overheads['empty 2']:.1f} ms (2). Starting a LocalCluster: "
        f"{startup[1]:.1f} s (1 worker), {startup[2]:.1f} s (2); warming it up (each worker "
        "builds the Model and loads the compiled loop from the on-disk cache) is not in the "
        f"figures. Worker memory after the sweep (RSS): {memory[2] / 2**20:.0f} MiB.",
    ]
    return {
        "markdown": lines,
        "figures": figures,
        "rows": {
            "rates": {name: steps / wall for name, (wall, _, _) in rows.items()},
            "overhead": overheads,
            "startup": startup,
            "memory": memory,
            "efficiency_2_workers": two,
            "same": same,
        },
    }


if __name__ == "__main__":
    print("\n".join(run(quick="--quick" in sys.argv)["markdown"]))
