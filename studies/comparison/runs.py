"""One scenario x controller flight and its figures of merit (one row of a table)."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

import rotoropt
from rotoropt.physics import rotation_body_from_inertial

from .controllers import ControllerSpec, GainsSource, time_pid_steps
from .scenarios import Scenario

__all__ = ["Run", "fly_one"]

_DT = 1e-3
"""Physics step (s) of every flight."""
_LOST = 1.0
"""m: a flight that ends farther than this from its reference has lost it."""
_AT_LIMIT = 1e-3
"""A rotor command within this fraction of Omega_max of a bound counts as at the limit."""
PID_TIMING = (
    "compiled PID alone (C), one call = 1 position/velocity update + 5 attitude/rate/"
    "allocation updates (100 Hz), timed per call along the flown trajectory"
)
MPC_TIMING = "whole controller call in Python (50 Hz), QP solve included, timed by the MPC"


@dataclass(frozen=True)
class Run:
    """The outcome of one flight (``result`` is ``None`` unless ``status == "ok"``)."""

    scenario: str
    controller: str
    status: str
    """``"ok"``, ``"diverged"`` or ``"not run"``."""
    message: str = ""
    metrics: dict = field(default_factory=dict)
    result: object = None
    """The :class:`rotoropt.FlightResult` (kept for the figures, not written to JSON)."""

    def to_dict(self) -> dict:
        return {
            "scenario": self.scenario,
            "controller": self.controller,
            "status": self.status,
            "message": self.message,
            **self.metrics,
        }


def _controller(spec: ControllerSpec, model: rotoropt.Model):
    if spec.key == "lmpc":
        return rotoropt.LinearMpc(model)
    if spec.key == "nmpc":
        return rotoropt.NonlinearMpc(model)
    return "pid"


def _health(scenario: Scenario, model: rotoropt.Model, time_: np.ndarray) -> np.ndarray:
    disturbances = scenario.disturbances or rotoropt.Disturbances()
    return disturbances.sample(time_, model.parameters).rotor_health


def _at_limit(result, health: np.ndarray) -> np.ndarray:
    """(N,) bool: any working rotor commanded to within 0.1 % of Omega_max of a bound."""
    command = result.rotor_command
    span = _AT_LIMIT * result.omega_max
    limit = (command >= result.omega_max - span) | (command <= result.omega_min + span)
    return np.any(limit & (health > 0), axis=1)


def figures_of_merit(scenario: Scenario, result, health: np.ndarray) -> dict:
    """Tracking, settling, energy, saturation and tilt of one flight (JSON-ready)."""
    metrics = result.metrics()
    error = result.position_error
    steady = result.time >= scenario.steady_after
    yaw_error = np.angle(np.exp(1j * (result["psi"] - result["ref_yaw"])))
    tilt = np.degrees(
        np.arccos(np.clip(_thrust_axis_vertical(result["phi"], result["theta"]), -1, 1))
    )
    return {
        "rmse": metrics.rmse,
        "steady_rmse": float(np.sqrt(np.mean(error[steady] ** 2))),
        "max_error": metrics.max_error,
        "final_error": float(error[-1]),
        "settling_time": metrics.settling_time,
        "overshoot": metrics.overshoot,
        "energy": metrics.energy,
        "saturated_fraction": metrics.saturated_fraction,
        "rotor_limit_fraction": float(np.mean(_at_limit(result, health))),
        "max_tilt_deg": float(np.max(tilt)),
        "max_yaw_error_deg": float(np.max(np.abs(np.degrees(yaw_error)))),
    }


def _thrust_axis_vertical(phi: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Cosine of the tilt: the down component of body b3, entry (3, 3) of R_nb, evaluated
    from rotoropt's own rotation matrix."""
    p, t = ca.SX.sym("phi"), ca.SX.sym("theta")
    entry = ca.Function("b3_down", [p, t], [rotation_body_from_inertial(p, t, 0)[2, 2]])
    return np.asarray(entry.map(phi.size)(phi, theta), dtype=float).ravel()


def fly_one(
    scenario: Scenario,
    spec: ControllerSpec,
    model: rotoropt.Model,
    gains: GainsSource | None,
) -> Run:
    """Fly ``scenario`` with ``spec`` on ``model`` (the controller's nominal model).

    A PID without gains (no tuned gains available) is ``"not run"``; a flight that
    diverges is ``"diverged"`` with the simulator's message.
    """
    if spec.kind == "pid" and gains is None:
        return Run(scenario.name, spec.key, "not run", "no tuned gains available")
    if spec.kind == "pid" and gains.origin == "tuning failed":
        return Run(scenario.name, spec.key, "not run", "the tuner found no feasible gains")
    controller = _controller(spec, model)
    start = time.perf_counter()
    try:
        result = rotoropt.fly(
            model,
            scenario.reference,
            controller=controller,
            gains=gains.gains if gains is not None else None,
            disturbances=scenario.disturbances,
            duration=scenario.duration,
            dt=_DT,
        )
    except rotoropt.errors.SimulationError as error:
        at = f"t = {error.time:.2f} s" if error.time is not None else "an unknown time"
        faults = scenario.disturbances is not None and scenario.disturbances.faults
        unaware = faults and not spec.handles_rotor_health
        message = f"diverged at {at}" + (" (does not use the rotor-health signal)" * unaware)
        return Run(scenario.name, spec.key, "diverged", message)
    wall = time.perf_counter() - start
    health = _health(scenario, model, result.time)
    metrics = figures_of_merit(scenario, result, health)
    metrics["wall_time"] = wall
    if spec.kind == "pid":
        per = int(round(1.0 / (gains.gains.outer_rate * _DT)))
        rows = np.arange((len(result.time) - 1) // per) * per
        steps = time_pid_steps(model, gains.gains, result, dt=_DT, health=health[rows])
        metrics.update(
            control_rate=gains.gains.outer_rate,
            control_steps=len(steps),
            step_time_median=float(np.median(steps)),
            step_time_p99=float(np.percentile(steps, 99)),
            wall_per_step=wall / len(steps),
            failures=0,
            iteration_limited=0,
            timing=PID_TIMING,
            gains=gains.origin,
            gains_detail=gains.detail,
        )
    else:
        info = result.controller_info
        metrics.update(
            control_rate=controller.rate,
            control_steps=int(info["steps"]),
            step_time_median=float(info["solve_time_median"]),
            step_time_p99=float(info["solve_time_p99"]),
            wall_per_step=wall / max(int(info["steps"]), 1),
            failures=int(info["failures"]),
            iteration_limited=int(info["iteration_limited"]),
            timing=MPC_TIMING,
        )
    for key, value in metrics.items():
        if isinstance(value, float) and not math.isfinite(value):
            raise ValueError(f"{scenario.name}/{spec.key}: {key} = {value!r} is not finite")
    lost = metrics["final_error"] > _LOST
    message = f"lost the reference: final error {metrics['final_error']:.1f} m" if lost else ""
    return Run(scenario.name, spec.key, "ok", message, metrics, result)
