"""Closed-loop flights: :func:`fly` (one vehicle), :func:`fly_batch` (many, through ``map``).

With the built-in PID the whole flight is ``ClosedLoop.period`` iterated with
``mapaccum`` (in chunks of about a second, so a diverging run stops early), compiled
to C when a compiler is present. A Python :class:`Controller` is called at its own
rate while the plant between calls (speed loop + RK4 steps) runs as one Function.
"""

from __future__ import annotations

import math
import weakref
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import casadi as ca
import numpy as np

from rotoropt._util.codegen import compiled_or_vm
from rotoropt._util.fast_call import BoundFunction
from rotoropt.analysis._allocation import hover_rotor_speeds
from rotoropt.errors import SimulationError
from rotoropt.model._model import Model
from rotoropt.model._resolve import as_model
from rotoropt.model._simulate import (
    check_attitude,
    evaluation_failure,
    first_bad_row,
    flight_condition,
)
from rotoropt.physics._frames import rotation_inertial_from_body
from rotoropt.pid._gains import PidGains, default_gains
from rotoropt.pid._law import INTERNAL_NAMES, state_slices
from rotoropt.sim._closed_loop import ClosedLoop, integrator
from rotoropt.sim._results import FlightResult
from rotoropt.vehicle._parts import Vehicle

__all__ = ["Controller", "fly", "resolve_model"]

_CHUNK_SECONDS = 1.0
#: Most physics steps one :func:`fly` logs. Every step stores ~60-100 floats (state, rotor
#: signals, controller internals), so 2e6 steps (2000 s at 1 ms) is ~1.5 GB with the copies
#: made while assembling the result; longer flights are refused instead of exhausting memory.
MAX_STEPS = 2_000_000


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


# ------------------------------------------------------------------ helpers
_LOOPS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def resolve_model(vehicle: Vehicle | Model | str | Path) -> Model:
    """A :class:`Model` from a Model, a Vehicle, a preset name or a vehicle file path
    (memoised per Vehicle, see :func:`rotoropt.model._resolve.as_model`)."""
    return as_model(vehicle)


def loop_for(
    model: Model, gains: PidGains, dt: float, motors: bool, log: bool, tableau="heun"
) -> ClosedLoop:
    """The :class:`ClosedLoop` of ``model`` at these rates, built once per model."""
    cache = _LOOPS.setdefault(model, {})
    tableau = integrator(tableau)
    key = (gains.outer_rate, gains.inner_rate, float(dt), bool(motors), bool(log), tableau.name)
    if key not in cache:
        cache[key] = ClosedLoop.for_gains(
            model, gains, dt=dt, motors=motors, log=log, tableau=tableau
        )
    return cache[key]


def model_default_gains(model: Model, dt: float) -> PidGains:
    """:func:`default_gains` of ``model`` at ``dt``, worked out once per model (frozen)."""
    return model.derived(f"default_gains dt={dt!r}", lambda: default_gains(model, dt=dt))


def runner(loop: ClosedLoop, function_key: str, build, compiled: bool | None):
    """A Function of the loop, compiled when asked/possible; kept with the loop."""

    def make():
        if loop.model.symbol is ca.SX:
            return compiled_or_vm(build(), compiled)[0]
        if compiled:
            raise RuntimeError(
                f"compiled=True: {loop.model.vehicle.name} uses blade-element rotors (MX), "
                "which are not code-generated; use compiled=False"
            )
        return build()

    return loop.derived(("runner", function_key, compiled), make)


def _mapaccum(function: ca.Function, periods: int, loop: ClosedLoop, key: str):
    # The key holds the Function itself, not its id, so a freed one is never mistaken.
    return loop.derived(
        ("mapaccum", key, function, periods),
        lambda: function.mapaccum(f"{function.name()}_x{periods}", periods, 3),
    )


def start_row(reference, row: np.ndarray) -> np.ndarray:
    """The reference row just before t = 0: a step's start point and heading."""
    row = np.array(row, dtype=float)
    if getattr(reference, "step_from", None) is not None:
        row[0:3] = reference.step_from
        row[9] = getattr(reference, "start_yaw", row[9])
    return row


def initial_state(model: Model, x0, reference_row: np.ndarray, motors: bool) -> np.ndarray:
    """The plant's initial state: ``x0`` or hover at ``reference_row`` (see :func:`start_row`)."""
    hover = hover_rotor_speeds(model)
    if x0 is None:
        x = np.zeros(12)
        x[0:3] = reference_row[0:3]
        x[8] = reference_row[9]
    else:
        x = np.asarray(x0, dtype=float).ravel()
    n = model.n_rotors
    if x.shape == (12,) and motors:
        x = np.concatenate([x, hover])
    expected = 12 + n if motors else 12
    if x.shape != (expected,):
        raise ValueError(f"x0 has shape {x.shape}; expected (12,) or ({12 + n},)")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"x0 = {x.tolist()} is not finite")
    check_attitude(x[7], what="x0")
    return x


def initial_controller_state(loop: ClosedLoop, x: np.ndarray, reference_row, hover) -> np.ndarray:
    sl = state_slices(loop.model.n_rotors)
    xc = np.zeros(loop.sizes.nc)
    r_bn = np.asarray(rotation_inertial_from_body(x[6], x[7], x[8]), dtype=float)
    xc[sl["vel_prev"]] = r_bn @ x[3:6]
    xc[sl["rate_prev"]] = x[9:12]
    xc[sl["yaw_ref"]] = reference_row[9]
    xc[sl["acc_ff_prev"]] = reference_row[6:9]  # no jerk spike at the first update
    xc[sl["omega_cmd"]] = hover
    return xc


def raise_diverged(name: str, time: np.ndarray, states: np.ndarray, k: int, kind: str):
    last = states[max(k - 1, 0)]
    raise SimulationError(
        f"flight of {name} stopped at t = {time[k]:.4g} s ({kind}): state "
        f"{np.array2string(states[k], precision=4, max_line_width=10**6)}; last good state (t = "
        f"{time[max(k - 1, 0)]:.4g} s) {np.array2string(last, precision=4, max_line_width=10**6)}",
        time=float(time[k]),
    )


@contextmanager
def evaluation_guard(model: Model, t: float, state: np.ndarray, wind: np.ndarray, name=None):
    """Turn a CasADi evaluation error in the stretch of flight from ``t`` (s), ``state`` and
    ``wind`` (3,) NED m/s into a :class:`SimulationError` that names the flight condition
    (a blade-element inflow solve fails in the vortex-ring state)."""
    try:
        yield
    except RuntimeError as error:
        if isinstance(error, SimulationError):
            raise
        condition = f"flight from t = {t:.4g} s at {flight_condition(state, wind)}"
        message = evaluation_failure(model, error, condition)
        if name is not None:
            message = message.replace(model.vehicle.name, name, 1)
        raise SimulationError(message, time=float(t)) from error


def sample_inputs(model: Model, reference, disturbances, steps: int, dt: float):
    """Reference and disturbance samples at the step times ``k dt``, k = 0..steps."""
    from rotoropt.disturbances._models import Disturbances

    time = np.arange(steps + 1) * dt
    ref = np.asarray(reference.sample(time).as_array(), dtype=float)
    dist = (disturbances or Disturbances()).sample(time[:-1], model.parameters)
    return time, ref, dist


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
    from rotoropt.sim._python_loop import fly_python

    return fly_python(
        model,
        reference,
        controller,
        gains,
        disturbances,
        duration,
        dt,
        motors,
        x0,
        compiled,
        integrator,
    )


def _positive_time(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ValueError(f"{name} = {value!r}: must be a positive time in seconds")
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} = {value!r}: must be a positive time in seconds")
    return float(value)


def check_flight_arguments(duration, dt, disturbances, reference) -> None:
    """Refuse, before any Function is built, what :func:`fly` cannot act on.

    A non-positive or non-finite ``duration`` or ``dt``, more than :data:`MAX_STEPS`
    steps, a reference without ``sample``, disturbances of another type, a rotor fault
    or a gust that would happen only after the flight has ended.
    """
    from rotoropt.disturbances._models import Disturbances

    duration = _positive_time(duration, "duration")
    dt = _positive_time(dt, "dt")
    steps = duration / dt
    if steps > MAX_STEPS:
        raise ValueError(
            f"duration / dt = {duration:g} s / {dt:g} s = {steps:.3g} steps: more than the "
            f"{MAX_STEPS:.0e} steps fly() logs in memory; shorten the flight, use a larger dt, "
            "or fly_batch() (which keeps one sample per outer period)"
        )
    if not callable(getattr(reference, "sample", None)):
        raise ValueError(
            f"reference = {reference!r}: expected a reference with sample(time), such as "
            "rotoropt.references.hold((0, 0, -1)) or rotoropt.references.circle(1.0, 5.0)"
        )
    if disturbances is None:
        return
    if not isinstance(disturbances, Disturbances):
        raise ValueError(f"disturbances = {disturbances!r}: expected a Disturbances or None")
    for fault in disturbances.faults:
        if not fault.at < duration:
            raise ValueError(
                f"RotorFault(rotor={fault.rotor}, at={fault.at:g}): the fault time is not "
                f"before the end of the {duration:g} s flight, so it would never happen"
            )
    gust = disturbances.gust
    if gust is not None and not gust.start < duration:
        raise ValueError(
            f"Gust(start={gust.start:g}): the gust starts after the {duration:g} s flight ends"
        )


def check_model_arguments(model: Model, disturbances, x0, motors: bool) -> None:
    """Refuse an ``x0`` of the wrong shape or a :class:`RotorFault` on a rotor the vehicle
    does not have (0-based index), before the closed loop is built."""
    if x0 is not None:
        x = np.asarray(x0, dtype=float).ravel()
        n = model.n_rotors
        shapes = ((12,), (12 + n,)) if motors else ((12,),)
        if x.shape not in shapes or not np.all(np.isfinite(x)):
            raise ValueError(
                f"x0 = {np.array2string(x, precision=4)}: expected {' or '.join(map(str, shapes))}"
                " finite numbers (CONVENTIONS.md state order)"
            )
    for fault in getattr(disturbances, "faults", ()):
        if fault.rotor >= model.n_rotors:
            raise ValueError(
                f"RotorFault(rotor={fault.rotor}): {model.vehicle.name} has rotors 0.."
                f"{model.n_rotors - 1} (RotorFault counts from 0; the CLI and reports from 1)"
            )


def _fly_pid(model, reference, gains, disturbances, duration, dt, motors, x0, compiled, tableau):
    loop = loop_for(model, gains, dt, motors, log=True, tableau=tableau)
    periods = max(1, int(round(duration / loop.period_time)))
    k_steps = loop.steps
    steps = periods * k_steps
    time, ref, dist = sample_inputs(model, reference, disturbances, steps, dt)
    row0 = start_row(reference, ref[0])
    x = x_start = initial_state(model, x0, row0, motors)
    hover = hover_rotor_speeds(model)
    xc = initial_controller_state(loop, x, row0, hover)
    totals = np.zeros(2)
    starts = np.arange(periods) * k_steps
    inner = np.arange(loop.inner_per_outer) * loop.steps_per_inner
    per_period = {
        "ref": ref[starts].T,
        "p": dist.parameters[starts].T,
        "wind": dist.wind.reshape(periods, 3 * k_steps).T,
        "health": dist.rotor_health[starts].T,
        "noise": dist.noise[(starts[:, None] + inner[None, :]).ravel()]
        .reshape(periods, 12 * loop.inner_per_outer)
        .T,
    }
    function = runner(loop, "period", lambda: loop.period, compiled)
    chunk = max(1, int(round(_CHUNK_SECONDS / loop.period_time)))
    logs = []
    bound: dict[int, BoundFunction] = {}  # per call: a BoundFunction's buffers are not shared
    g, pc = gains.vector(), model.parameters.values
    for start in range(0, periods, chunk):
        count = min(chunk, periods - start)
        cols = slice(start, start + count)
        if count not in bound:
            bound[count] = BoundFunction(_mapaccum(function, count, loop, "period"))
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
    log = np.hstack(logs).T  # (steps, rows)
    layout = loop.log_layout()
    values = _held(log[:, layout["internals"]])
    groups, names, k = {}, {}, 0
    for group, columns in INTERNAL_NAMES:
        groups[group], names[group] = values[:, k : k + len(columns)], columns
        k += len(columns)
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
        internals=(groups, names),
    )


def build_result(
    model: Model,
    controller: str,
    time: np.ndarray,
    ref: np.ndarray,
    x_start: np.ndarray,
    log: np.ndarray,
    layout: dict[str, slice],
    loop: ClosedLoop,
    *,
    saturated: np.ndarray,
    idle: float,
    reference,
    internals: tuple[dict, dict] | None = None,
    info: dict | None = None,
) -> FlightResult:
    """Assemble a :class:`FlightResult` from a (steps, rows) log with rows named by ``layout``."""
    internals = internals if internals is not None else ({}, {})  # fresh dicts per flight
    state = np.vstack([x_start, log[:, layout["state"]]])
    command = _held(log[:, layout["omega_cmd"]])
    omega_max = model.omega_max
    result = FlightResult(
        vehicle=model.vehicle.name,
        controller=controller,
        time=time,
        state=state,
        state_names=model.motor_state_names if loop.motors else model.state_names,
        reference=ref,
        rotor_speed=state[:, 12:] if loop.motors else command,
        rotor_command=command,
        voltage=_held(log[:, layout["voltage"]]),
        current=_held(log[:, layout["current"]]),
        power=_held(log[:, layout["power"]]).ravel(),
        energy=np.concatenate([[0.0], np.cumsum(log[:, layout["power"]].ravel()) * loop.dt]),
        saturated=np.concatenate([saturated, saturated[-1:]]),
        internals=internals[0],
        internal_names=internals[1],
        omega_min=idle * omega_max,
        omega_max=omega_max,
        v_max=model.v_max,
        step_from=getattr(reference, "step_from", None),
        step_to=getattr(reference, "step_to", None),
        controller_info=info or {},
    )
    for name, array in result.columns().items():
        if not np.all(np.isfinite(array)):
            raise SimulationError(f"flight of {model.vehicle.name}: column {name} is not finite")
    return result


def _held(rows: np.ndarray) -> np.ndarray:
    """Values held over each step, with the last row repeated to match N + 1 samples."""
    return np.vstack([rows, rows[-1:]])


def controller_info(controller: Any) -> dict:
    getter = getattr(controller, "internals", None)
    return dict(getter()) if callable(getter) else {}
