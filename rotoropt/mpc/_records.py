"""What the MPCs report: one solved step of the linear MPC, and run statistics."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["MpcStatistics", "MpcStep", "statistics"]


@dataclass(frozen=True, eq=False)
class MpcStep:
    """One solved control step (returned by :meth:`LinearMpc.solve`)."""

    inputs: np.ndarray
    """Planned relative speed-squared deviations (N, n), as the QP returned them (inside
    the box up to the solver tolerance)."""
    omega: np.ndarray
    """Rotor speed command (n,) rad/s: the first planned input, clipped into the box."""
    slack: np.ndarray
    """Allowances (N, 7) >= 0 beyond the soft limits on the four tilt faces and the three
    velocities: ``sigma_k`` times each limit (one relative slack per step)."""
    x0: np.ndarray
    """The measured state in heading coordinates (12,), or (12 + n,) with the rotor
    states ``s`` last (``actuator_lag``)."""
    disturbance: np.ndarray
    """The disturbance estimate used (6,)."""
    status: str
    """The QP solver's status text."""
    iterations: int
    residual: float
    """The QP's primal residual ``|A z - proj(A z)|_inf`` (constraint violation)."""
    failed: bool
    """True when the solver failed and the shifted previous plan was applied."""


@dataclass(frozen=True)
class MpcStatistics:
    """What the MPC did over a run (since the last ``reset``)."""

    steps: int
    """Control steps solved."""
    failures: int
    """Steps where the solver failed and the shifted previous solution was applied."""
    iteration_limited: int
    """Steps that stopped at the iteration budget (their iterate was applied)."""
    time_limited: int
    """Steps stopped by the opt-in wall-clock cap (``MpcConfig.real_time``; always 0
    without it). Only these make a flight depend on the machine and its load."""
    guarded: int
    """Nonlinear MPC: inexact or capped SQP steps whose predicted states were re-simulated
    from their inputs instead of being applied as a full step (0 for the linear MPC)."""
    reinitialised: int
    """Nonlinear MPC: steps whose linearisation or QP failed, after which the plan was
    re-initialised by a forward simulation of the shifted inputs (0 for the linear MPC)."""
    solve_time_median: float
    """Median wall time of one control step (s), Python overhead included."""
    solve_time_p99: float
    """99th percentile of the same (s)."""
    iterations_median: float
    """Median solver iterations per step."""

    def to_dict(self) -> dict:
        return {
            "steps": self.steps,
            "failures": self.failures,
            "iteration_limited": self.iteration_limited,
            "time_limited": self.time_limited,
            "guarded": self.guarded,
            "reinitialised": self.reinitialised,
            "solve_time_median": self.solve_time_median,
            "solve_time_p99": self.solve_time_p99,
            "iterations_median": self.iterations_median,
        }


def statistics(
    times: list[float],
    iterations: list[int],
    failures: int,
    limited: int,
    time_limited: int = 0,
    guarded: int = 0,
    reinitialised: int = 0,
) -> MpcStatistics:
    """An :class:`MpcStatistics` from per-step records."""
    t = np.asarray(times) if times else np.zeros(1)
    return MpcStatistics(
        steps=len(times),
        failures=failures,
        iteration_limited=limited,
        time_limited=time_limited,
        guarded=guarded,
        reinitialised=reinitialised,
        solve_time_median=float(np.median(t)),
        solve_time_p99=float(np.percentile(t, 99)),
        iterations_median=float(np.median(iterations)) if iterations else 0.0,
    )


def internals(stats: MpcStatistics, disturbance) -> dict:
    """A controller's ``internals()``: its statistics and its disturbance estimate
    (body-axis accelerations du..dw in m/s^2, angular dp..dr in rad/s^2), as a flat dict."""
    out = stats.to_dict()
    for name, value in zip(("du", "dv", "dw", "dp", "dq", "dr"), disturbance, strict=True):
        out[f"disturbance_{name}"] = float(value)
    return out
