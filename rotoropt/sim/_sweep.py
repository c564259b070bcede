"""Monte-Carlo sweeps: many cases x many samples, in this process or on a Dask cluster.

:func:`sweep` flies every :class:`SweepCase` (vehicle, reference, controller, gains,
disturbances, duration) once per sample, each sample with its own plant dispersion
(:class:`Dispersion`) and disturbance seed, and returns an ``xarray.Dataset``
(``docs/sweeps.md``). The samples' random numbers come from ``numpy.random.SeedSequence``
keyed by the sample index (:func:`sample_draws`), so any subset of a sweep is reproduced
bit for bit, whatever the chunking, the backend or the number of workers.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from rotoropt.model._resolve import as_vehicle

from ._setup import check_flight_arguments
from ._sweep_exec import describe_scheduler, run_tasks
from ._sweep_run import Task
from ._sweep_spec import Dispersion, SweepCase, sample_draws
from ._sweep_store import Collector

__all__ = ["sweep"]

PID_STEPS_PER_SECOND = 1.0e5
"""Vehicle-steps per second of one core in a compiled PID batch (docs/benchmarks.md,
"Sweeps"): sizes the chunks of PID cases. Only the scheduling depends on it."""
PYTHON_COST = {"lmpc": 0.08, "nmpc": 0.25}
"""Wall seconds per simulated second of one Python-controlled flight on one core (measured
on the Crazyflie, docs/benchmarks.md); other factories count as ``nmpc``."""


def _positive(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating):
        raise ValueError(f"{name} = {value!r}: must be a positive number")
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} = {value!r}: must be a positive number")
    return float(value)


def _count(value, name: str, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ValueError(f"{name} = {value!r}: must be an integer >= {minimum}")
    return int(value)


def _samples(samples) -> list[int]:
    if isinstance(samples, int | np.integer) and not isinstance(samples, bool):
        return list(range(_count(samples, "samples")))
    if isinstance(samples, Sequence | range | np.ndarray):
        out = [_count(s, "samples[...]", 0) for s in samples]
        if not out or len(set(out)) != len(out):
            raise ValueError(f"samples = {samples!r}: need distinct sample indices >= 0")
        return out
    raise ValueError(f"samples = {samples!r}: an integer count or a list of sample indices")


def chunk_size(case: SweepCase, dt: float, chunk_seconds: float = 1.0) -> int:
    """Samples per chunk for about ``chunk_seconds`` of compute on one core."""
    if case.batched:
        steps = case.duration / dt
        return max(1, int(round(chunk_seconds * PID_STEPS_PER_SECOND / steps)))
    cost = (
        PYTHON_COST.get(case.controller, PYTHON_COST["nmpc"])
        if isinstance(case.controller, str)
        else PYTHON_COST["nmpc"]
    )
    return max(1, int(round(chunk_seconds / (cost * case.duration))))


def sweep(
    cases: Sequence[SweepCase],
    *,
    samples: int | Sequence[int] = 1,
    dispersion: Dispersion | None = None,
    seed: int = 0,
    dt: float = 1e-3,
    output_dt: float = 0.01,
    series: bool = False,
    scheduler=None,
    workers: int | None = None,
    chunk: int | None = None,
    threads: int = 2,
    compiled: bool | None = None,
    store: str | Path | None = None,
    progress: bool = False,
    retries: int = 2,
    lost_distance: float = 1.0,
    timings: dict | None = None,
):
    """Fly every case once per sample; return the metrics (and time series) as a Dataset.

    Parameters
    ----------
    cases : sequence of SweepCase
        See :func:`sweep_grid` for a Cartesian product of vehicles, references, controllers,
        gains, disturbances and durations.
    samples : int or sequence of int
        How many samples (0..samples-1), or which sample indices (a subset of a larger
        sweep: the same indices give the same flights bit for bit).
    dispersion : Dispersion, optional
        Plant dispersion of mass, inertia and thrust coefficient (none by default).
    seed : int >= 0
        Root of the ``SeedSequence`` (:func:`sample_draws`).
    dt : float, s
        Physics step.
    output_dt : float, s
        Interval of the samples the metrics (and time series) use; a whole multiple of
        ``dt`` and of the PID's outer period (0.01 s with the default gains).
    series : bool
        Also return the time series (dims ``case, sample, time``).
    scheduler : None, "dask", str or distributed.Client
        ``None``: this process (PID batches through CasADi ``map`` with ``threads``);
        ``"dask"``: a new ``LocalCluster`` of ``workers`` processes; an address or a Client:
        that cluster. Needs the ``sweep`` extra.
    workers : int, optional
        Worker processes of the LocalCluster (the core count by default).
    chunk : int, optional
        Samples per chunk; by default about one second of compute (:func:`chunk_size`).
    threads : int
        CasADi ``map`` threads in this process (Dask workers use one).
    compiled : bool, optional
        As for :func:`rotoropt.fly`.
    store : path, optional
        Stream the results to this zarr store and return it opened lazily.
    progress : bool
        Show a progress bar (tqdm) on stderr.
    retries : int
        Dask: how often a chunk that raised is rerun (a chunk lost with its worker is
        rerun by the scheduler in any case).
    lost_distance : float, m
        A flight ending farther than this from its reference has failed (``lost``).
    timings : dict, optional
        Receives ``wall``, ``compute`` (summed over the chunks) and ``chunks``: seconds of
        wall time, not part of the results.

    Returns
    -------
    xarray.Dataset
        Metrics (``rmse``, ``steady_rmse``, ``max_error``, ``final_error``,
        ``settling_time``, ``overshoot``, ``energy``, ``saturated_fraction``, ``max_tilt``;
        NaN for a diverged flight), ``status`` (0 ok, 1 diverged, 2 lost),
        ``failure_time`` and ``retried`` (per case; ``attrs["retried_cases"]``).
    """
    began = time.perf_counter()
    dt, output_dt = _grid(dt, output_dt)
    cases, flown = _check_cases(cases, dt)
    indices = _samples(samples)
    dispersion, seed, lost_distance, threads, retries, chunk = _check_options(
        dispersion, seed, lost_distance, threads, retries, chunk
    )

    scales, seeds = sample_draws(seed, indices, dispersion)
    n_time = max(int(round(c.duration / output_dt)) + 1 for c in cases)
    template = Task(
        index=0,
        case_index=0,
        case=flown[0],
        samples=(),
        scales=scales[:0],
        seeds=seeds[:0],
        dt=dt,
        output_dt=output_dt,
        n_time=n_time,
        series=series,
        compiled=compiled,
        threads=threads if scheduler is None else 1,
        lost_distance=lost_distance,
    )
    tasks = _tasks(template, flown, indices, scales, seeds, chunk)
    attrs = _attributes(seed, dispersion, dt, output_dt, lost_distance, scheduler, cases)
    collector = Collector(cases, indices, scales, seeds, n_time, output_dt, series, attrs, store)
    compute = []

    def on_result(result, retried: bool) -> None:
        compute.append(result.compute_time)
        collector.add(result, retried)

    run_tasks(
        tasks, on_result, scheduler=scheduler, workers=workers, retries=retries, progress=progress
    )
    dataset = collector.finish()
    if timings is not None:
        timings.update(
            wall=time.perf_counter() - began, compute=float(np.sum(compute)), chunks=len(tasks)
        )
    return dataset


def _check_options(dispersion, seed, lost_distance, threads, retries, chunk) -> tuple:
    """The sweep's scalar options, checked (a clear error naming the value)."""
    dispersion = Dispersion() if dispersion is None else dispersion
    if not isinstance(dispersion, Dispersion):
        raise ValueError(f"dispersion = {dispersion!r}: expected a Dispersion or None")
    return (
        dispersion,
        _count(seed, "seed", 0),
        _positive(lost_distance, "lost_distance"),
        _count(threads, "threads"),
        _count(retries, "retries", 0),
        None if chunk is None else _count(chunk, "chunk"),
    )


def _check_cases(cases, dt: float) -> tuple[list[SweepCase], list[SweepCase]]:
    """The cases as given and as flown: the latter with each vehicle resolved to its
    :class:`~rotoropt.Vehicle` here, once (a preset name or file would otherwise be read
    again by every chunk, some milliseconds each)."""
    cases = list(cases)
    if not cases or not all(isinstance(c, SweepCase) for c in cases):
        raise ValueError("cases must be a non-empty list of SweepCase (see sweep_grid)")
    flown = []
    for k, case in enumerate(cases):
        try:
            check_flight_arguments(case.duration, dt, case.disturbances, case.reference)
        except ValueError as error:
            raise ValueError(f"cases[{k}]: {error}") from error
        flown.append(replace(case, vehicle=as_vehicle(case.vehicle, name=f"cases[{k}].vehicle")))
    return cases, flown


def _grid(dt, output_dt) -> tuple[float, float]:
    """The physics step and the output interval (s), checked: the latter a whole multiple."""
    dt, output_dt = _positive(dt, "dt"), _positive(output_dt, "output_dt")
    ratio = output_dt / dt
    if not np.isclose(ratio, round(ratio), rtol=1e-9, atol=0.0) or round(ratio) < 1:
        raise ValueError(f"output_dt = {output_dt:g} s is not a whole multiple of dt = {dt:g} s")
    return dt, output_dt


def _tasks(template: Task, cases, indices, scales, seeds, chunk: int | None) -> list[Task]:
    """The sweep's chunks: each case's samples in runs of ``chunk`` (by default
    :func:`chunk_size`), numbered in order; ``template`` gives the shared fields."""
    tasks = []
    for c, case in enumerate(cases):
        per = chunk or chunk_size(case, template.dt)
        for start in range(0, len(indices), per):
            rows = slice(start, start + per)
            tasks.append(
                replace(
                    template,
                    index=len(tasks),
                    case_index=c,
                    case=case,
                    samples=tuple(indices[rows]),
                    scales=scales[rows],
                    seeds=seeds[rows],
                )
            )
    return tasks


def _attributes(seed, dispersion, dt, output_dt, lost_distance, scheduler, cases) -> dict:
    """The result's attributes: what a reader needs to reproduce any of its samples."""
    return {
        "seed": seed,
        "seed_rule": "sample s draws from numpy SeedSequence(seed, spawn_key=(s,)).spawn(2): "
        "[0] the dispersion (3 uniforms), [1] the Disturbances seed",
        "dispersion_mass": dispersion.mass,
        "dispersion_inertia": dispersion.inertia,
        "dispersion_k_thrust": dispersion.k_thrust,
        "dt": dt,
        "output_dt": output_dt,
        "lost_distance": lost_distance,
        "scheduler": describe_scheduler(scheduler),
        "controllers": [
            c.controller if isinstance(c.controller, str) else repr(c.controller) for c in cases
        ],
    }
