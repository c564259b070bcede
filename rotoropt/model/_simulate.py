"""Open-loop simulation: fixed-step Runge-Kutta over the model, in one CasADi call."""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from rotoropt._util.fast_call import evaluate
from rotoropt.errors import GimbalLockError, SimulationError
from rotoropt.model._integrators import ButcherTableau, as_tableau, explicit_rk_step
from rotoropt.model._model import Model
from rotoropt.model._resolve import as_model
from rotoropt.physics._frames import GIMBAL_MARGIN, rotation_body_from_inertial
from rotoropt.physics._rigid_body import ATTITUDE, N_BODY_STATES, RATES, THETA, VELOCITY
from rotoropt.vehicle._parts import Vehicle

__all__ = [
    "GIMBAL_MARGIN",
    "RUNAWAY_LIMITS",
    "SimulationResult",
    "check_attitude",
    "first_bad_row",
    "simulate",
]


@dataclass(frozen=True)
class SimulationResult:
    """Time histories of an open-loop run.

    ``state[k]`` is the state at ``time[k]`` and ``inputs[k]`` the input held from
    ``time[k]`` to ``time[k + 1]`` (the last row repeats the final input).
    """

    time: np.ndarray
    """(N + 1,) s."""
    state: np.ndarray
    """(N + 1, nx), SI units, columns named by :attr:`state_names` (``state`` as in
    :class:`~rotoropt.sim.FlightResult`)."""
    inputs: np.ndarray
    """(N + 1, nu): rotor speeds (rad/s) or, with motors, voltages (V)."""
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]

    def __getitem__(self, name: str) -> np.ndarray:
        """The column named ``name``, from the states or the inputs."""
        if name in self.state_names:
            return self.state[:, self.state_names.index(name)]
        if name in self.input_names:
            return self.inputs[:, self.input_names.index(name)]
        raise KeyError(
            f"no column {name!r}; columns are {list(self.state_names + self.input_names)}"
        )

    @property
    def states(self) -> np.ndarray:
        """Deprecated name of :attr:`state`."""
        warnings.warn(
            "SimulationResult.states is deprecated; use .state (as in FlightResult)",
            DeprecationWarning,
            stacklevel=2,
        )
        return self.state

    @property
    def final_state(self) -> np.ndarray:
        return self.state[-1]


def check_attitude(theta: float, *, what: str = "the attitude") -> None:
    """Raise :class:`GimbalLockError` when ``theta`` (rad) is within the gimbal margin of ±pi/2."""
    if not math.isfinite(theta) or abs(theta) >= math.pi / 2 - GIMBAL_MARGIN:
        raise GimbalLockError(
            f"{what} has pitch theta = {math.degrees(theta):.3f} deg, at or within "
            f"{math.degrees(GIMBAL_MARGIN):.2f} deg of +-90 deg (gimbal lock): ZYX Euler angles "
            "and W(phi, theta) are singular there"
        )


RUNAWAY_LIMITS = {"position": 1e5, "velocity": 1e3, "rates": 1e3}
"""Beyond these magnitudes (m, m/s, rad/s) a run has diverged, even while still finite."""


def first_bad_row(states: np.ndarray) -> tuple[int, str] | None:
    """Index and kind of the first non-finite, gimbal-locked or runaway row of (N, >= 12).

    The kind is ``"non-finite state"``, ``"gimbal lock"`` or ``"divergence"``; ``None``
    when every row is good.
    """
    finite = np.all(np.isfinite(states), axis=1)
    with np.errstate(invalid="ignore"):
        locked = np.abs(states[:, THETA]) >= math.pi / 2 - GIMBAL_MARGIN
        runaway = (
            (np.max(np.abs(states[:, 0:3]), axis=1) > RUNAWAY_LIMITS["position"])
            | (np.max(np.abs(states[:, 3:6]), axis=1) > RUNAWAY_LIMITS["velocity"])
            | (np.max(np.abs(states[:, RATES]), axis=1) > RUNAWAY_LIMITS["rates"])
        )
    bad = ~finite | locked | runaway
    if not bad.any():
        return None
    k = int(np.argmax(bad))
    kind = "non-finite state" if not finite[k] else ("gimbal lock" if locked[k] else "divergence")
    return k, kind


def evaluation_failure(model: Model, error: RuntimeError, condition: str) -> str:
    """Explain a CasADi evaluation failure at ``condition`` (the flight condition in words);
    with blade-element rotors it is the inflow solve."""
    if model.symbol is ca.MX:
        return (
            f"{model.vehicle.name}, {condition}: the blade-element inflow solve (Newton) "
            "failed; momentum theory has no reliable root in the vortex-ring state (steep "
            "descent or an updraft through the discs, -2 v_h < V_c < 0, v_h the hover induced "
            "velocity): keep the descent rate (or updraft) lower or use the quadratic "
            "propeller model"
        )
    return (
        f"{model.vehicle.name}, {condition}: the model could not be evaluated: "
        f"{str(error).strip().splitlines()[-1]}"
    )


def flight_condition(state: np.ndarray, wind: np.ndarray) -> str:
    """The flight condition of a (12,) or (12 + n,) ``state`` in ``wind`` (3,) NED m/s, in
    words: climb rate, horizontal speed, wind, and the air's speed up through level discs."""
    velocity = (
        np.asarray(rotation_body_from_inertial(*state[ATTITUDE]), dtype=float).T @ state[VELOCITY]
    )
    air = velocity - np.asarray(wind, dtype=float).ravel()
    return (
        f"climb {0.0 - velocity[2]:.3g} m/s, horizontal speed {np.hypot(*velocity[:2]):.3g} m/s, "
        f"wind {np.array2string(np.asarray(wind, float).ravel(), precision=3)} m/s NED (air "
        f"{air[2]:.3g} m/s up through level rotor discs)"
    )


def simulate(
    model: Model | Vehicle,
    x0,
    inputs: Callable[[float], np.ndarray] | np.ndarray,
    *,
    duration: float,
    dt: float = 1e-3,
    motors: bool = False,
    wind=(0.0, 0.0, 0.0),
    integrator: ButcherTableau | str = "rk4",
    tableau: ButcherTableau | None = None,
) -> SimulationResult:
    """Simulate open-loop inputs with a fixed-step Runge-Kutta method.

    Parameters
    ----------
    model : Model or Vehicle
    x0 : (12,) array, or (12 + n,) with ``motors=True``
        Initial state (see CONVENTIONS.md for the order and units).
    inputs : (n,) array or callable ``t -> (n,)``
        Rotor speeds (rad/s), or voltages (V) with ``motors=True``. Voltages are
        clipped to ``[0, v_max]`` as a real supply would; rotor speeds to ``>= 0``.
    duration : float, s
    dt : float, s
        Step; the inputs are held over each step (zero-order hold).
    motors : bool
        Use :attr:`Model.dynamics_motors` (voltages in, rotor speeds as states).
    wind : (3,) array, m/s
        Constant wind in NED.
    integrator : str or ButcherTableau
        ``"rk4"`` (the default), ``"rk3"``, ``"heun"``, ``"euler"`` or a
        :class:`ButcherTableau`, as everywhere in rotoropt. ``tableau=`` is its deprecated
        former name.

    Raises
    ------
    SimulationError
        When the state becomes non-finite or the pitch reaches gimbal lock; the
        message gives the time and the state.
    """
    model = as_model(model)
    if tableau is not None:
        warnings.warn(
            "simulate(tableau=...) is deprecated; use integrator=", DeprecationWarning, stacklevel=2
        )
        integrator = tableau
    method = as_tableau(integrator)
    if not (duration > 0 and math.isfinite(duration)):
        raise ValueError(f"duration = {duration!r}: must be a positive time in seconds")
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"dt = {dt!r}: the step must be a positive time in seconds")
    x0 = _initial_state(model, x0, motors)
    steps = max(1, int(round(duration / dt)))
    time = np.arange(steps + 1) * dt
    u = _input_samples(model, inputs, time, motors)
    f = model.dynamics_motors_wind if motors else model.dynamics_wind
    run = explicit_rk_step(f, dt, method).mapaccum("run", steps)
    wind_col = np.asarray(wind, dtype=float).reshape(3, 1)
    try:
        trajectory = evaluate(run, x0, u[:-1].T, wind_col)[0].T
    except RuntimeError as error:
        condition = f"open-loop run from {flight_condition(x0, wind_col)}"
        raise SimulationError(evaluation_failure(model, error, condition)) from error
    states = np.vstack([x0, trajectory])
    _raise_if_diverged(states, time)
    names = model.motor_state_names if motors else model.state_names
    input_names = model.voltage_names if motors else model.rotor_speed_names
    return SimulationResult(time, states, u, names, input_names)


def _initial_state(model: Model, x0, motors: bool) -> np.ndarray:
    """``x0`` as a flat float array, checked for size and gimbal lock."""
    nx = N_BODY_STATES + model.n_rotors if motors else N_BODY_STATES
    x0 = np.asarray(x0, dtype=float).ravel()
    if x0.shape != (nx,):
        raise ValueError(
            f"x0 has shape {x0.shape}; expected ({nx},) "
            f"({'12 + n rotor speeds' if motors else '12 rigid-body states'})"
        )
    check_attitude(x0[THETA], what="the initial state")
    return x0


def _input_samples(model: Model, inputs, time: np.ndarray, motors: bool) -> np.ndarray:
    """(N + 1, n) inputs at ``time``, clipped to what the supply (or a rotor) can give."""
    n = model.n_rotors
    if callable(inputs):
        u = np.array([np.asarray(inputs(t), dtype=float).ravel() for t in time])
    else:
        u = np.tile(np.asarray(inputs, dtype=float).ravel(), (len(time), 1))
    if u.shape != (len(time), n):
        raise ValueError(f"inputs give {u.shape[1:]} values per step; expected {n} (one per rotor)")
    return np.clip(u, 0.0, model.v_max) if motors else np.maximum(u, 0.0)


def _raise_if_diverged(states: np.ndarray, time: np.ndarray) -> None:
    """Raise :class:`SimulationError` at the first non-finite, gimbal-locked or runaway row."""
    bad = first_bad_row(states)
    if bad is None:
        return
    k, kind = bad
    last = states[max(k - 1, 0)]
    detail = {
        "gimbal lock": f"pitch theta = {math.degrees(states[k, THETA]):.2f} deg",
        "non-finite state": "the state is no longer finite",
        "divergence": f"the state ran away: {np.array2string(states[k], precision=4)}",
    }[kind]
    raise SimulationError(
        f"simulation stopped at t = {time[k]:.4g} s ({kind}): {detail}; last good state "
        f"{np.array2string(last, precision=4)}",
        time=float(time[k]),
    )
