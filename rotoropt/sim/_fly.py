"""Closed-loop flights: :func:`fly` (one vehicle), :func:`fly_batch` (many, through ``map``).

With the built-in PID the whole flight is ``ClosedLoop.period`` iterated with
``mapaccum`` (in chunks of about a second, so a diverging run stops early), compiled
to C when a compiler is present. A Python :class:`Controller` is called at its own
rate while the plant between calls (speed loop + RK4 steps) runs as one Function.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from rotoropt._util.fast_call import BoundFunction
from rotoropt.analysis._allocation import hover_rotor_speeds
from rotoropt.model._model import Model
from rotoropt.model._simulate import (
    first_bad_row,
)
from rotoropt.physics._rigid_body import N_BODY_STATES
from rotoropt.pid._gains import PidGains
from rotoropt.pid._law import INTERNAL_NAMES
from rotoropt.sim._python_loop import fly_python
from rotoropt.sim._results import FlightResult
from rotoropt.sim._setup import (
    CHUNK_SECONDS,
    build_result,
    check_flight_arguments,
    check_model_arguments,
    evaluation_guard,
    held,
    initial_controller_state,
    initial_state,
    loop_for,
    mapaccum,
    model_default_gains,
    raise_diverged,
    resolve_model,
    runner,
    sample_inputs,
    start_row,
)
from rotoropt.vehicle._parts import Vehicle

__all__ = ["Controller", "fly"]


@runtime_checkable
class Controller(Protocol):
    """A controller written in Python, flown by :func:`fly` at ``rate`` Hz.

    ``fly`` calls ``set_reference(reference)`` if the controller has it (for
    preview), then ``reset(model, x0)`` with the controller's :class:`Model` and the
    initial plant state, then at every control period ``controller(t, measured,
    reference_row)``: ``t`` in s, ``measured`` the plant state plus sensor noise on
    its first 12 entries ((12 + n,) with motor dynamics, the last n being the rotor
    speeds, else (12,)), ``reference_row`` (11,) in ``REFERENCE_FIELDS`` order. It
    returns the rotor-speed command (n,) rad/s, which ``fly`` clips to
    ``[0, omega_max]`` and holds; the motors follow it through the speed loop. An
    optional ``set_rotor_health(health)`` is called before the first control period and
    whenever the rotor health changes (``health`` (n,): each rotor's thrust
    effectiveness, 1 healthy, 0 failed, from the flight's
    :class:`~rotoropt.disturbances.RotorFault` disturbances; the PID's allocation gets the same
    signal). An optional ``internals()`` is called once at the end; its dict is stored
    in :attr:`FlightResult.controller_info`.
    """

    rate: float

    def reset(self, model: Model, x0: np.ndarray) -> None: ...

    def __call__(self, t: float, measured: np.ndarray, reference: np.ndarray) -> np.ndarray: ...


# ---------------------------------------------------------------------- fly
def fly(
    vehicle: Vehicle | Model | str | Path,
    reference,
    *,
    controller: str | Controller = "pid",
    gains: PidGains | None = None,
    disturbances=None,
    duration: float,
    dt: float = 1e-3,
    motors: bool = True,
    x0=None,
    compiled: bool | None = None,
    integrator: str = "heun",
) -> FlightResult:
    """Fly ``vehicle`` along ``reference`` in closed loop.

    Parameters
    ----------
    vehicle : Vehicle, Model, preset name or path
        The controller uses this vehicle's nominal model; the plant is the same
        vehicle perturbed by ``disturbances`` (mismatch, faults).
    reference : Reference
        Anything with ``sample(time) -> ReferenceSamples`` (``rotoropt.references``).
    controller : "pid" or Controller
        The built-in cascaded PID, or a Python controller (see :class:`Controller`).
    gains : PidGains, optional
        PID gains; :func:`default_gains` of the vehicle by default.
    disturbances : Disturbances, optional
        Wind, gusts, turbulence, mismatch, rotor faults, sensor noise.
    duration : float, s
        Rounded to a whole number of outer periods (PID) or control periods.
    dt : float, s
        Physics step (RK4).
    motors : bool
        BLDC motor dynamics with the speed loop, or ideal actuators.
    x0 : (12,) or (12 + n,) array, optional
        Initial plant state; hover at the reference's start by default.
    compiled : bool, optional
        ``None``: compile to C when a compiler is present; ``True``: require it;
        ``False``: CasADi's SX virtual machine.
    integrator : {"heun", "rk3", "rk4", "euler"}
        Physics integrator (see :class:`ClosedLoop`; Heun is accurate to < 1e-6 m at 1 ms).

    Raises
    ------
    SimulationError
        When the flight diverges (non-finite state, gimbal lock, runaway); the
        message gives the time and the state.
    """
    check_flight_arguments(duration, dt, disturbances, reference)
    model = resolve_model(vehicle)
    check_model_arguments(model, disturbances, x0, motors)
    if isinstance(controller, str):
        if controller != "pid":
            raise ValueError(f"controller = {controller!r}: use 'pid' or a Controller object")
        gains = gains if gains is not None else model_default_gains(model, dt)
        return _fly_pid(
            model, reference, gains, disturbances, duration, dt, motors, x0, compiled, integrator
        )
    arguments = (gains, disturbances, duration, dt, motors, x0, compiled, integrator)
    return fly_python(model, reference, controller, *arguments)


def _fly_pid(model, reference, gains, disturbances, duration, dt, motors, x0, compiled, integrator):
    loop = loop_for(model, gains, dt, motors, log=True, integrator=integrator)
    periods = max(1, int(round(duration / loop.period_time)))
    time, ref, dist = sample_inputs(model, reference, disturbances, periods * loop.steps, dt)
    row0 = start_row(reference, ref[0])
    x_start = initial_state(model, x0, row0, motors)
    xc = initial_controller_state(loop, x_start, row0, hover_rotor_speeds(model))
    per_period = _period_inputs(loop, ref, dist, periods)
    function = runner(loop, "period", lambda: loop.period, compiled)
    log = _run_periods(model, loop, function, gains, time, x_start, xc, per_period, periods)
    layout = loop.log_layout()
    return build_result(
        model,
        "pid",
        time,
        ref,
        x_start,
        log,
        layout,
        loop,
        saturated=log[:, layout["saturated"]].ravel() > 0.5,
        idle=gains["idle"],
        reference=reference,
        internals=_internals(log[:, layout["internals"]]),
    )


def _period_inputs(loop, ref, dist, periods: int) -> dict[str, np.ndarray]:
    """The per-step samples regrouped into one column per outer period, as
    ``ClosedLoop.period`` takes them (reference, parameters and health at the period's
    start, wind at every step, sensor noise at every inner period)."""
    k_steps = loop.steps
    starts = np.arange(periods) * k_steps
    inner = np.arange(loop.inner_per_outer) * loop.steps_per_inner
    return {
        "ref": ref[starts].T,
        "p": dist.parameters[starts].T,
        "wind": dist.wind.reshape(periods, 3 * k_steps).T,
        "health": dist.rotor_health[starts].T,
        "noise": dist.noise[(starts[:, None] + inner[None, :]).ravel()]
        .reshape(periods, N_BODY_STATES * loop.inner_per_outer)
        .T,
    }


def _run_periods(model, loop, function, gains, time, x, xc, per_period, periods: int):
    """Iterate ``function`` (one outer period) over the flight, a chunk of periods per
    call, stopping at the first chunk that diverges; returns the (steps, rows) log."""
    k_steps = loop.steps
    chunk = max(1, int(round(CHUNK_SECONDS / loop.period_time)))
    totals = np.zeros(2)
    logs = []
    bound: dict[int, BoundFunction] = {}  # per call: a BoundFunction's buffers are not shared
    g, pc = gains.vector(), model.parameters.values
    for start in range(0, periods, chunk):
        count = min(chunk, periods - start)
        cols = slice(start, start + count)
        if count not in bound:
            bound[count] = BoundFunction(mapaccum(function, count, loop, "period"))
        with evaluation_guard(model, time[start * k_steps], x, per_period["wind"][:3, start]):
            out = bound[count](
                x,
                xc,
                totals,
                per_period["ref"][:, cols],
                g,
                per_period["p"][:, cols],
                pc,
                per_period["wind"][:, cols],
                per_period["health"][:, cols],
                per_period["noise"][:, cols],
            )
        log = out[3].copy()
        logs.append(log)
        bad = first_bad_row(log[: loop.sizes.nx].T)
        if bad is not None:
            states = np.vstack([x, log[: loop.sizes.nx].T])
            offset = start * k_steps
            raise_diverged(model.vehicle.name, time[offset:], states, bad[0] + 1, bad[1])
        x, xc, totals = (out[k][:, -1].copy() for k in range(3))
    return np.hstack(logs).T


def _internals(columns: np.ndarray):
    """The PID's logged internals, held between updates and split into its named groups."""
    values = held(columns)
    groups, names, k = {}, {}, 0
    for group, group_columns in INTERNAL_NAMES:
        groups[group], names[group] = values[:, k : k + len(group_columns)], group_columns
        k += len(group_columns)
    return groups, names
