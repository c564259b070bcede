"""What every flight needs before and after its loop, shared by fly, fly_batch, the
Python-controller loop, the tuner and the C export.

The closed loop for a model and gains (:func:`loop_for`, one per model, gains layout and
integrator), its compiled runner, the initial plant and controller states, the disturbance
samples, the checks of a flight's arguments, the divergence guard and the assembly of a
:class:`~rotoropt.sim.FlightResult` from a log.
"""

from __future__ import annotations

import math
import weakref
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from rotoropt._util.codegen import compiled_or_vm
from rotoropt.analysis._allocation import hover_rotor_speeds
from rotoropt.errors import SimulationError
from rotoropt.model._integrators import as_tableau
from rotoropt.model._model import Model
from rotoropt.model._resolve import as_model
from rotoropt.model._simulate import (
    check_attitude,
    evaluation_failure,
    flight_condition,
)
from rotoropt.physics._frames import rotation_inertial_from_body
from rotoropt.physics._rigid_body import (
    N_BODY_STATES,
    PHI,
    POSITION,
    PSI,
    RATES,
    ROTOR_SPEEDS,
    THETA,
    VELOCITY,
)
from rotoropt.pid._gains import PidGains, default_gains
from rotoropt.pid._law import state_slices
from rotoropt.references._row import REF_ACCELERATION, REF_POSITION, REF_YAW
from rotoropt.sim._closed_loop import ClosedLoop
from rotoropt.sim._results import FlightResult
from rotoropt.vehicle._parts import Vehicle

__all__ = [
    "CHUNK_SECONDS",
    "MAX_STEPS",
    "build_result",
    "check_flight_arguments",
    "check_model_arguments",
    "controller_info",
    "evaluation_guard",
    "held",
    "initial_controller_state",
    "initial_state",
    "loop_for",
    "mapaccum",
    "model_default_gains",
    "raise_diverged",
    "resolve_model",
    "runner",
    "sample_inputs",
    "start_row",
]

CHUNK_SECONDS = 1.0


#: Most physics steps one :func:`fly` logs. Every step stores ~60-100 floats (state, rotor
#: signals, controller internals), so 2e6 steps (2000 s at 1 ms) is ~1.5 GB with the copies
#: made while assembling the result; longer flights are refused instead of exhausting memory.
MAX_STEPS = 2_000_000


def resolve_model(vehicle: Vehicle | Model | str | Path) -> Model:
    """A :class:`Model` from a Model, a Vehicle, a preset name or a vehicle file path
    (memoised per Vehicle, see :func:`rotoropt.model._resolve.as_model`)."""
    return as_model(vehicle)


# The closed loops built for each model, dropped with it.
_LOOPS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def loop_for(
    model: Model, gains: PidGains, dt: float, motors: bool, log: bool, integrator="heun"
) -> ClosedLoop:
    """The :class:`ClosedLoop` of ``model`` at these rates, built once per model."""
    cache = _LOOPS.setdefault(model, {})
    tableau = as_tableau(integrator)
    key = (gains.outer_rate, gains.inner_rate, float(dt), bool(motors), bool(log), tableau.name)
    if key not in cache:
        cache[key] = ClosedLoop.for_gains(
            model, gains, dt=dt, motors=motors, log=log, integrator=tableau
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


def mapaccum(function: ca.Function, periods: int, loop: ClosedLoop, key: str):
    # The key holds the Function itself, not its id, so a freed one is never mistaken.
    return loop.derived(
        ("mapaccum", key, function, periods),
        lambda: function.mapaccum(f"{function.name()}_x{periods}", periods, 3),
    )


def start_row(reference, row: np.ndarray) -> np.ndarray:
    """The reference row just before t = 0: a step's start point and heading."""
    row = np.array(row, dtype=float)
    if getattr(reference, "step_from", None) is not None:
        row[REF_POSITION] = reference.step_from
        row[REF_YAW] = getattr(reference, "start_yaw", row[REF_YAW])
    return row


def initial_state(model: Model, x0, reference_row: np.ndarray, motors: bool) -> np.ndarray:
    """The plant's initial state: ``x0`` or hover at ``reference_row`` (see :func:`start_row`)."""
    hover = hover_rotor_speeds(model)
    if x0 is None:
        x = np.zeros(N_BODY_STATES)
        x[POSITION] = reference_row[REF_POSITION]
        x[PSI] = reference_row[REF_YAW]
    else:
        x = np.asarray(x0, dtype=float).ravel()
    n = model.n_rotors
    if x.shape == (N_BODY_STATES,) and motors:
        x = np.concatenate([x, hover])
    expected = N_BODY_STATES + n if motors else N_BODY_STATES
    if x.shape != (expected,):
        raise ValueError(f"x0 has shape {x.shape}; expected (12,) or ({N_BODY_STATES + n},)")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"x0 = {x.tolist()} is not finite")
    check_attitude(x[7], what="x0")
    return x


def initial_controller_state(loop: ClosedLoop, x: np.ndarray, reference_row, hover) -> np.ndarray:
    sl = state_slices(loop.model.n_rotors)
    xc = np.zeros(loop.sizes.nc)
    r_bn = np.asarray(rotation_inertial_from_body(x[PHI], x[THETA], x[PSI]), dtype=float)
    xc[sl["vel_prev"]] = r_bn @ x[VELOCITY]
    xc[sl["rate_prev"]] = x[RATES]
    xc[sl["yaw_ref"]] = reference_row[REF_YAW]
    xc[sl["acc_ff_prev"]] = reference_row[REF_ACCELERATION]  # no jerk spike at the first update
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
        shapes = ((N_BODY_STATES,), (N_BODY_STATES + n,)) if motors else ((N_BODY_STATES,),)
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
    command = held(log[:, layout["omega_cmd"]])
    omega_max = model.omega_max
    result = FlightResult(
        vehicle=model.vehicle.name,
        controller=controller,
        time=time,
        state=state,
        state_names=model.motor_state_names if loop.motors else model.state_names,
        reference=ref,
        rotor_speed=state[:, ROTOR_SPEEDS] if loop.motors else command,
        rotor_command=command,
        voltage=held(log[:, layout["voltage"]]),
        current=held(log[:, layout["current"]]),
        power=held(log[:, layout["power"]]).ravel(),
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


def held(rows: np.ndarray) -> np.ndarray:
    """Values held over each step, with the last row repeated to match N + 1 samples."""
    return np.vstack([rows, rows[-1:]])


def controller_info(controller: Any) -> dict:
    getter = getattr(controller, "internals", None)
    return dict(getter()) if callable(getter) else {}
