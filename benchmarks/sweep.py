"""Scaling of Monte-Carlo sweeps: in-process against Dask LocalClusters of 1 and 2 workers.

    python benchmarks/sweep.py [--quick]      # prints the section's markdown

A PID sweep (hummingbird preset, 1 m step, 1 s flights at 1 kHz, mass +-10 %, inertia
+-15 %, kT +-5 %) of 10,000 flights (quick: 80), flown by ``rotoropt.sim.sweep``:

* the sweep in this process (``fly_batch`` on chunks of flights), 1 and 2 CasADi threads;
* the machine's ceiling: the same in-process sweep (1 thread) in 1 and in 2 independent
  processes started together, no Dask: what two cores of this machine give two
  processes running the same compiled chunks;
* the sweep on a LocalCluster of 1 and of 2 single-threaded worker processes
  (``sweep_cluster``), each cluster warmed up first (its workers build the Model and
  load the compiled loop once); and, as an ablation, 2 workers with Dask's default
  worker settings (profiler and monitors on, ``QUIET_WORKERS`` off).

Efficiency: vehicle-steps/s per worker over the in-process rate on one core (the sweep
in this process, 1 thread), measured in the same run so that the load of a shared
machine affects both; and over the 2-process ceiling. Scheduler overhead per chunk:
``(workers * wall - sum of the chunks' compute time) / chunks`` (a chunk's compute time
covers all a worker does for it: flying and scoring), the CPU time the client process
(which hosts the scheduler and the nannies) spends per chunk, and the round trip of an
empty task.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import resource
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


def _ceiling_process(case, dispersion, flights, chunk, barrier, queue) -> None:
    """One process of the ceiling: warm up, wait for the others, time the sweep."""
    _, _, sweep = _api()
    sweep([case], samples=chunk, chunk=chunk, dispersion=dispersion, threads=1)
    barrier.wait()
    began = time.perf_counter()
    sweep([case], samples=flights, chunk=chunk, dispersion=dispersion, threads=1)
    queue.put(time.perf_counter() - began)


def _ceiling(case, dispersion, flights: int, chunk: int) -> dict[int, float]:
    """Wall seconds per process of the same in-process sweep in 1 and in 2 independent
    processes started together (no Dask): the machine's own 2-process factor."""
    context = multiprocessing.get_context("spawn")
    walls = {}
    for n in (1, 2):
        barrier, queue = context.Barrier(n), context.Queue()
        args = (case, dispersion, flights, chunk, barrier, queue)
        processes = [context.Process(target=_ceiling_process, args=args) for _ in range(n)]
        for process in processes:
            process.start()
        walls[n] = float(np.mean([queue.get() for _ in processes]))
        for process in processes:
            process.join()
    return walls


def _client_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def _on_cluster(workers: int, quiet: bool, case, kwargs) -> dict:
    """The sweep on a warmed-up LocalCluster: timings, overheads, the result."""
    from distributed import Client

    from rotoropt.sim import stop_workers, sweep_cluster

    _, _, sweep = _api()
    began = time.perf_counter()
    with sweep_cluster(workers, quiet=quiet) as cluster, Client(cluster) as client:
        startup = time.perf_counter() - began
        # Warm-up: each worker builds its Model and loads the compiled loop, for the
        # chunk size of the sweep (the mapped Function depends on it).
        per = kwargs["chunk"] or 100
        sweep([case], samples=workers * per, chunk=per, dispersion=kwargs["dispersion"],
              scheduler=client)  # fmt: skip
        timings, cpu = {}, _client_cpu()
        result = sweep([case], scheduler=client, timings=timings, **kwargs)
        cpu = _client_cpu() - cpu
        began = time.perf_counter()
        client.gather(client.map(_noop, range(200), pure=False))
        empty = (time.perf_counter() - began) / 200
        memory = max(client.run(_worker_rss).values())
        stop_workers(client)
    return {
        "timings": timings,
        "result": result,
        "overhead": (workers * timings["wall"] - timings["compute"]) / timings["chunks"],
        "client_cpu": cpu / timings["chunks"],
        "empty": empty,
        "startup": startup,
        "memory": memory,
    }


def _measure(quick: bool) -> dict:
    """Every configuration, in one run."""
    Dispersion, SweepCase, sweep = _api()
    # Quick: 4 chunks of 20 short flights, to check that the section runs.
    flights, chunk = (80, 20) if quick else (10_000, None)
    reference = rotoropt.references.step((1.0, 0.0, -1.0), start=(0.0, 0.0, -1.0))
    case = SweepCase(_VEHICLE, reference, _DURATION, labels={"vehicle": _VEHICLE})
    dispersion = Dispersion(mass=0.1, inertia=0.15, k_thrust=0.05)
    kwargs = {"samples": flights, "dispersion": dispersion, "chunk": chunk}
    out = {"flights": flights, "load_start": os.getloadavg()[0], "walls": {}, "cluster": {}}
    # Warm-up in this process: the Model and the compiled loop (on-disk cache).
    sweep([case], samples=chunk or 100, chunk=chunk or 100, dispersion=dispersion, threads=1)
    results = {}
    for threads in (1, 2):
        timings = {}
        results[f"in-process {threads}"] = sweep([case], threads=threads, timings=timings, **kwargs)
        out["walls"][f"sweep in-process, {threads} thread{'s' * (threads > 1)}"] = (
            timings["wall"],
            threads,
        )
        out[f"chunks {threads}"] = timings["chunks"]
    ceiling_flights = 40 if quick else 2_000
    out["ceiling_flights"] = ceiling_flights
    out["ceiling"] = _ceiling(case, dispersion, ceiling_flights, chunk or 100)
    for workers, quiet in ((1, True), (2, True), *(((2, False),) if not quick else ())):
        measured = _on_cluster(workers, quiet, case, kwargs)
        results[f"dask {workers} {quiet}"] = measured.pop("result")
        out["cluster"][(workers, quiet)] = measured
    out["load_end"] = os.getloadavg()[0]
    out["same"] = all(
        np.array_equal(results["in-process 1"]["rmse"].values, r["rmse"].values)
        for r in results.values()
    )
    return out


def _cluster_name(workers: int, quiet: bool) -> str:
    name = f"sweep on LocalCluster, {workers} worker{'s' * (workers > 1)}"
    return name if quiet else f"{name}, Dask's default worker settings"


def run(quick: bool = False) -> dict:
    """Measure; ``{"markdown", "figures", "rows"}``."""
    m = _measure(quick)
    flights = m["flights"]
    steps = flights * int(round(_DURATION / 1e-3))
    walls = dict(m["walls"])
    for (workers, quiet), c in m["cluster"].items():
        walls[_cluster_name(workers, quiet)] = (c["timings"]["wall"], workers)
    base = steps / walls["sweep in-process, 1 thread"][0]
    ceiling = m["ceiling"][1] / m["ceiling"][2]  # per-process rate of 2 over that of 1
    figures, table = [], []
    for name, (wall, cores) in walls.items():
        rate = steps / wall
        efficiency = rate / cores / base
        table.append(
            f"| {name} | {cores} | {wall:.1f} | {rate:,.0f} | {rate / cores:,.0f} | "
            f"{efficiency:.2f} | {efficiency / (ceiling if cores == 2 else 1.0):.2f} |"
        )
        if "default" not in name:
            figures.append(
                Figure("sweeps", f"{flights} x {_VEHICLE} PID, 1 s", name, "vehicle-steps/s",
                       rate, rate, rate, 1)
            )  # fmt: skip
    ceiling_steps = m["ceiling_flights"] * 1000
    for n in (1, 2):
        rate = ceiling_steps / m["ceiling"][n]
        table.append(
            f"| ceiling: the in-process sweep (1 thread) in {n} independent process"
            f"{'es' * (n > 1)} ({m['ceiling_flights']:,} flights each) | {n} | "
            f"{m['ceiling'][n]:.1f} | {n * rate:,.0f} | {rate:,.0f} | "
            f"{rate / (ceiling_steps / m['ceiling'][1]):.2f} | 1.00 |"
        )
    c1, c2 = m["cluster"][(1, True)], m["cluster"][(2, True)]
    two = steps / c2["timings"]["wall"] / 2 / base
    chunks = c2["timings"]["chunks"]
    lines = [
        f"{flights:,} PID flights ({_VEHICLE} preset, 1 m step, 1 s at 1 kHz, BLDC motors, "
        "mass +-10 %, inertia +-15 %, kT +-5 %) flown by `rotoropt.sim.sweep`, metrics only, "
        f"in {chunks} chunks of about a second; {cpu_model()}, {os.cpu_count()} logical cores, "
        f"load average (1 min) {m['load_start']:.2f} at the start and {m['load_end']:.2f} at "
        "the end: the machine is shared with other jobs, so absolute rates move from run to "
        "run; the ratios compare runs made minutes apart in this one process. One run each "
        "(a sweep of 10,000 flights is its own average over its chunks). Generated by "
        "`python benchmarks/sweep.py`.",
        "",
        "| backend | cores | wall (s) | vehicle-steps/s | per core | efficiency | "
        "over the ceiling |",
        "|---|---:|---:|---:|---:|---:|---:|",
        *table,
        "",
        f"Efficiency: vehicle-steps/s per core over the in-process sweep on one core (the "
        f"issue's definition). Goal >= 0.8 for the 2-worker LocalCluster on >= 10,000 "
        f"flights: {two:.2f}, {'met' if two >= 0.8 and flights >= 10_000 else 'not met'}"
        f"{'' if flights >= 10_000 else ' (quick run: too few flights to judge)'}. "
        f"The ceiling: two independent processes flying the same sweep on this machine each "
        f"get {ceiling:.2f} of one process's rate (no Dask involved): what any 2-worker "
        f"backend can reach here (measured minutes apart from the other rows, so on a "
        f"loaded machine only roughly); against it the 2-worker cluster reaches "
        f"{two / ceiling:.2f} (last column: efficiency over the ceiling for 2 cores; the "
        f"ceiling's own rows are relative to its single process). The "
        f"2-worker cluster against the in-process sweep on 2 threads (the same cores, the "
        f"same run): {walls['sweep in-process, 2 threads'][0] / c2['timings']['wall']:.2f}. "
        f"Every backend gave the same metrics bit for bit: {m['same']}.",
        "",
        f"Scheduler overhead per chunk (workers x wall - the chunks' compute, flying and "
        f"scoring, over the chunks): {1e3 * c1['overhead']:.1f} ms with 1 worker, "
        f"{1e3 * c2['overhead']:.1f} ms with 2 (the chunks are "
        f"~{1e3 * c1['timings']['compute'] / c1['timings']['chunks']:.0f} ms); CPU time of "
        f"the client process (scheduler, nannies, result handling) per chunk: "
        f"{1e3 * c1['client_cpu']:.1f} ms (1 worker), {1e3 * c2['client_cpu']:.1f} ms (2). "
        f"An empty task's round trip: {1e3 * c1['empty']:.1f} ms (1 worker), "
        f"{1e3 * c2['empty']:.1f} ms (2). Starting a LocalCluster: {c1['startup']:.1f} s "
        f"(1 worker), {c2['startup']:.1f} s (2); warming it up (each worker builds the Model "
        "and loads the compiled loop from the on-disk cache) is not in the figures. Worker "
        f"memory after the sweep (RSS): {c2['memory'] / 2**20:.0f} MiB.",
    ]
    if (2, False) in m["cluster"]:
        d = m["cluster"][(2, False)]
        lines += [
            "",
            f"With Dask's default worker settings (profiler every 10 ms, event-loop tick "
            f"every 20 ms, memory monitor every 0.1 s) 2 workers reach "
            f"{steps / d['timings']['wall'] / 2 / base:.2f} (overhead "
            f"{1e3 * d['overhead']:.1f} ms per chunk); `sweep_cluster` slows them "
            "(`rotoropt.sim.sweep_cluster(workers, quiet=True)`).",
        ]
    return {
        "markdown": lines,
        "figures": figures,
        "rows": {
            "rates": {name: steps / wall for name, (wall, _) in walls.items()},
            "ceiling": ceiling,
            "overhead": {k: c["overhead"] for k, c in m["cluster"].items()},
            "efficiency_2_workers": two,
            "same": m["same"],
        },
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny sizes, to check the code runs")
    args = parser.parse_args(argv)
    print("\n".join(run(quick=args.quick)["markdown"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
