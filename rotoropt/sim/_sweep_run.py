"""One chunk of a sweep, as a worker flies it: a case and a run of its samples.

A :class:`Task` carries descriptions only (a :class:`SweepCase`, the samples' mismatch scales
and seeds); the worker builds the Model, the closed loop and the compiled Functions
itself, through the process-wide caches (``as_model`` per Vehicle, the closed loops per
Model, the on-disk code-generation cache keyed by content), so a worker process pays
for them once and keeps them. Python controllers (the MPCs) are built once per worker
and vehicle, and reset by ``fly`` before every flight (a reused MPC flies bit for bit
as a fresh one).

PID samples fly as one compiled ``fly_batch``; Python-controlled ones one by one with
``fly``. Both are scored on the same output grid (every ``output_dt``) by the same
code, so the metrics of the two kinds are comparable.
"""

from __future__ import annotations

import pickle
import threading
import time
from dataclasses import dataclass
from functools import cache

import casadi as ca
import numpy as np

from rotoropt._util.threads import one_blas_thread
from rotoropt.errors import SimulationError
from rotoropt.model._resolve import as_model
from rotoropt.physics._frames import rotation_body_from_inertial
from rotoropt.physics._rigid_body import N_BODY_STATES
from rotoropt.sim._metrics import flight_metrics

from ._sweep_spec import SweepCase

__all__ = ["METRICS", "SERIES", "STATUS", "Task", "ChunkResult", "run_chunk"]

METRICS = {
    "rmse": "m",
    "steady_rmse": "m",
    "max_error": "m",
    "final_error": "m",
    "settling_time": "s",
    "overshoot": "1",
    "energy": "J",
    "saturated_fraction": "1",
    "max_tilt": "rad",
}
"""Metric -> unit. Position errors are 3-D distances sampled every ``output_dt``;
``settling_time`` and ``overshoot`` are NaN except for step references (see
:func:`rotoropt.flight_metrics`); ``energy`` is the electrical energy of the whole flight
and ``saturated_fraction`` the share of time with the actuators saturated (as the flight
records it); ``max_tilt`` the largest angle between body b3 and down."""
SERIES = (*(f"{a}" for a in ("x", "y", "z", "u", "v", "w", "phi", "theta", "psi")),
          "p", "q", "r", "ref_x", "ref_y", "ref_z", "position_error")  # fmt: skip
"""Time series of the (case, sample, time) output: the 12 rigid-body states (SI, state
order of CONVENTIONS.md), the reference position and the position error (m)."""
STATUS = {0: "ok", 1: "diverged", 2: "lost"}
"""Flight outcome codes: ``lost`` ends farther than ``lost_distance`` from its reference."""


@dataclass(frozen=True)
class Task:
    """A chunk of work: samples ``samples`` of case ``case_index``."""

    index: int
    case_index: int
    case: SweepCase
    samples: tuple[int, ...]
    scales: np.ndarray
    """(k, 3) mass, inertia, k_thrust mismatch factors."""
    seeds: np.ndarray
    """(k,) disturbance seeds."""
    dt: float
    output_dt: float
    n_time: int
    """Length of the sweep's time axis (the longest case); shorter cases are NaN-padded."""
    series: bool
    compiled: bool | None
    threads: int
    lost_distance: float


@dataclass(frozen=True)
class ChunkResult:
    """What a chunk sends back: plain arrays."""

    index: int
    case_index: int
    samples: tuple[int, ...]
    metrics: np.ndarray
    """(k, len(METRICS))."""
    status: np.ndarray
    """(k,) int8, :data:`STATUS`."""
    failure_time: np.ndarray
    """(k,) s: when a diverged flight stopped (NaN otherwise)."""
    series: np.ndarray | None
    """(k, n_time, len(SERIES)), or ``None`` for a metrics-only sweep."""
    compute_time: float
    """s of wall time in the worker (for benchmarks; not part of the results)."""


_ONE_AT_A_TIME = threading.Lock()
"""Chunks in one process run one after the other: the process-wide caches (Models, closed
loops, controllers) and the code generator (it changes the working directory) are not
thread-safe. Parallelism comes from processes (one per core) and CasADi's own threads."""


def run_chunk(task: Task) -> ChunkResult:
    """Fly one chunk and score it (one BLAS thread: results must not depend on the core
    count). ``compute_time`` covers all of it: what a worker spends on a chunk."""
    with _ONE_AT_A_TIME, one_blas_thread():
        start = time.perf_counter()
        model = as_model(task.case.vehicle)
        flights = _pid_flights(task, model) if task.case.batched else _python_flights(task, model)
        metrics, status = _score(task, *flights)
        t, state, ref, _, _, failure_time = flights
        series = None
        if task.series:
            series = np.full((len(task.samples), task.n_time, len(SERIES)), np.nan)
            n = min(len(t), task.n_time)
            error = np.linalg.norm(state[..., 0:3] - ref, axis=2)
            series[:, :n] = np.concatenate([state, ref, error[..., None]], axis=2)[:, :n]
        compute_time = time.perf_counter() - start
    return ChunkResult(
        task.index,
        task.case_index,
        task.samples,
        metrics,
        status,
        failure_time,
        series,
        compute_time,
    )


_COLUMN = {name: k for k, name in enumerate(METRICS)}


def _score(task: Task, t, state, ref, energy, saturated, failure_time):
    """The chunk's (k, len(METRICS)) metrics and (k,) status codes."""
    k = len(task.samples)
    metrics = np.full((k, len(METRICS)), np.nan)
    status = np.where(np.isnan(failure_time), 0, 1).astype(np.int8)
    error = np.linalg.norm(state[..., 0:3] - ref, axis=2)
    tilt = _tilt(state[..., 6], state[..., 7])
    for b in np.flatnonzero(status == 0):
        # A Python-controlled flight may end a control period early: score what it flew.
        rows = np.all(np.isfinite(state[b]), axis=1)
        metrics[b] = _metrics(task.case, t[rows], state[b, rows], ref[b, rows], error[b, rows],
                              tilt[b, rows])  # fmt: skip
        metrics[b, _COLUMN["energy"]] = energy[b]
        metrics[b, _COLUMN["saturated_fraction"]] = saturated[b]
        if metrics[b, _COLUMN["final_error"]] > task.lost_distance:
            status[b] = 2
    return metrics, status


def _stride(interval: float, output_dt: float, what: str) -> int:
    stride = int(round(output_dt / interval))
    if stride < 1 or not np.isclose(stride * interval, output_dt, rtol=1e-9, atol=0.0):
        raise ValueError(
            f"output_dt = {output_dt:g} s is not a whole multiple of the {what} ({interval:g} s)"
        )
    return stride


def _pid_flights(task: Task, model):
    from rotoropt.sim._batch import fly_batch

    case = task.case
    result = fly_batch(
        model,
        case.reference,
        gains=case.gains,
        disturbances=[
            case.disturbances_for(s, seed) for s, seed in zip(task.scales, task.seeds, strict=True)
        ],
        duration=case.duration,
        dt=task.dt,
        compiled=task.compiled,
        threads=task.threads,
        on_divergence="nan",
    )
    stride = _stride(result.time[1] - result.time[0], task.output_dt, "PID's outer period")
    bad = np.isnan(result.state).any(axis=2)
    failure_time = np.where(bad.any(axis=1), result.time[np.argmax(bad, axis=1)], np.nan)
    duration = result.time[-1] - result.time[0]
    return (
        result.time[::stride],
        result.state[:, ::stride, :N_BODY_STATES],
        result.reference[:, ::stride, 0:3],
        result.energy[:, -1],
        result.saturated_time[:, -1] / duration,
        failure_time,
    )


def _python_flights(task: Task, model):
    from rotoropt.sim._fly import fly

    case = task.case
    stride = _stride(task.dt, task.output_dt, "physics step dt")
    n = int(round(case.duration / task.output_dt)) + 1
    t = np.arange(n) * task.output_dt
    k = len(task.samples)
    state, ref = np.full((k, n, N_BODY_STATES), np.nan), np.full((k, n, 3), np.nan)
    energy, saturated, failure_time = np.full(k, np.nan), np.full(k, np.nan), np.full(k, np.nan)
    controller = _controller(case.controller, model)
    for b, (scales, seed) in enumerate(zip(task.scales, task.seeds, strict=True)):
        try:
            result = fly(
                model,
                case.reference,
                controller=controller,
                disturbances=case.disturbances_for(scales, seed),
                duration=case.duration,
                dt=task.dt,
                compiled=task.compiled,
            )
        except SimulationError as error:
            failure_time[b] = error.time if error.time is not None else 0.0
            continue
        rows = result.state[::stride, :N_BODY_STATES][:n]
        state[b, : len(rows)], ref[b, : len(rows)] = rows, result.reference[::stride, 0:3][:n]
        energy[b] = result.energy[-1]
        saturated[b] = float(np.mean(result.saturated[:-1]))
    return t, state, ref, energy, saturated, failure_time


_CONTROLLERS: dict = {}


def _controller(spec, model):
    """The worker's controller for ``spec`` and ``model``, built once (``fly`` resets it)."""
    key = (spec if isinstance(spec, str) else pickle.dumps(spec), model.vehicle)
    if key not in _CONTROLLERS:
        if spec == "lmpc":
            from rotoropt.mpc._linear import LinearMpc

            _CONTROLLERS[key] = LinearMpc(model)
        elif spec == "nmpc":
            from rotoropt.mpc._nonlinear import NonlinearMpc

            _CONTROLLERS[key] = NonlinearMpc(model)
        else:
            _CONTROLLERS[key] = spec(model)
    return _CONTROLLERS[key]


@cache
def _tilt_function() -> ca.Function:
    phi, theta = ca.SX.sym("phi"), ca.SX.sym("theta")
    # The down component of body b3 is entry (3, 3) of R_nb: the cosine of the tilt.
    cos_tilt = rotation_body_from_inertial(phi, theta, 0)[2, 2]
    return ca.Function("tilt", [phi, theta], [ca.acos(ca.fmin(ca.fmax(cos_tilt, -1), 1))])


def _tilt(phi: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Angle (rad) between body b3 and down, from rotoropt's rotation matrix."""
    flat = phi.size
    if flat == 0:
        return np.zeros(phi.shape)
    out = _tilt_function().map(flat)(phi.ravel(), theta.ravel())
    return np.asarray(out, dtype=float).reshape(phi.shape)


def _metrics(case: SweepCase, t, state, ref, error, tilt) -> np.ndarray:
    step_from = getattr(case.reference, "step_from", None)
    step_to = getattr(case.reference, "step_to", None)
    zeros = np.zeros(t.size)
    m = flight_metrics(
        t,
        state[:, 0:3],
        ref,
        power=zeros,
        current=zeros,
        saturated=zeros.astype(bool),
        step_from=step_from,
        step_to=step_to,
    )
    steady = t >= case.steady_after
    values = {
        "rmse": m.rmse,
        "steady_rmse": float(np.sqrt(np.mean(error[steady] ** 2))) if steady.any() else np.nan,
        "max_error": m.max_error,
        "final_error": float(error[-1]),
        "settling_time": np.nan if m.settling_time is None else m.settling_time,
        "overshoot": np.nan if m.overshoot is None else m.overshoot,
        "energy": np.nan,
        "saturated_fraction": np.nan,
        "max_tilt": float(np.max(tilt)),
    }
    return np.array([values[key] for key in METRICS])
