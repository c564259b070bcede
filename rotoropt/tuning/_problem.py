"""The NLP of :func:`rotoropt.tune_pid`: decision variables, cost and constraints.

Decision variables are groups of gains (:func:`decision_groups`), each scaled by its
initial value; :func:`tuning_problem` builds the scenario cost
(:mod:`rotoropt.tuning._objective`, wrapped for ipopt by
:class:`rotoropt.tuning._function.SimulationFunction`), the rotor-speed headroom / tilt
constraint and the ``|S_ii(j w)| <= Ms_max`` constraints of every actuator channel broken at
the plant input with the whole cascade closed (:mod:`rotoropt.pid._margins_input`) as CasADi
Functions of the scaled gains.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from rotoropt.analysis._linearise import linearize
from rotoropt.analysis._trim import trim
from rotoropt.model._model import Model
from rotoropt.pid._gains import GAIN_NAMES, PidGains, gain_layout
from rotoropt.pid._margins import hover_channels
from rotoropt.pid._margins_input import input_sensitivity_function
from rotoropt.tuning._function import SimulationFunction
from rotoropt.tuning._objective import Scenario, build_objective, dispersions

__all__ = ["Problem", "decision_groups", "tuning_problem"]

_LOOPS_XY = ("pos_p", "vel_p", "vel_i", "vel_d")
_LOOPS_RP = ("att_p", "rate_p", "rate_i", "rate_d")
# Gains whose default is 0 get this scale and the range [0, 4 scale].
_ZERO_SCALE = {"vel_d": 0.05, "rate_d": 0.02}
# The CasADi grid (200 log-spaced points per channel) misses the true peak of |S| by up to
# 0.1 % (measured against a 2000-point grid on tuned gains); bound Ms_max / 1.003.
_MS_SAFETY = 1.003


def decision_groups(
    *, symmetric: bool = True, filters: bool = False
) -> tuple[tuple[str, ...], ...]:
    """Groups of gain names that share one decision variable, in order.

    ``symmetric`` ties roll to pitch and north (x) to east (y); ``filters`` adds the
    derivative filter time constants ``vel_d_tau`` and ``rate_d_tau``.
    """
    groups: list[tuple[str, ...]] = []
    for term in _LOOPS_XY:
        if symmetric:
            groups += [(f"{term}_x", f"{term}_y"), (f"{term}_z",)]
        else:
            groups += [(f"{term}_{a}",) for a in "xyz"]
    for term in _LOOPS_RP:
        if symmetric:
            groups += [(f"{term}_roll", f"{term}_pitch"), (f"{term}_yaw",)]
        else:
            groups += [(f"{term}_{a}",) for a in ("roll", "pitch", "yaw")]
    if filters:
        groups += [("vel_d_tau",), ("rate_d_tau",)]
    return tuple(groups)


@dataclass(frozen=True)
class Problem:
    """The tuning NLP over the scaled decision vector ``theta`` (gains = base + mapping theta)."""

    groups: tuple[tuple[str, ...], ...]
    mapping: np.ndarray  # (n_gains, n_theta): gains = base + mapping @ theta
    base: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    cost: ca.Function  # theta -> J
    simulation: SimulationFunction  # theta -> (J, headroom), numeric, cached
    constraint: ca.Function  # theta -> g
    upper_g: np.ndarray
    labels: tuple[str, ...]
    channels: tuple
    system: object
    weights: tuple[float, float]
    constraint_ms: ca.Function | None = None  # theta -> |S_in| on the grid (no simulation)

    def gains(self, theta) -> np.ndarray:
        return self.base + self.mapping @ np.asarray(theta, float)

    def theta_of(self, gains: PidGains) -> np.ndarray:
        """The decision vector closest to ``gains`` (least squares), clipped to the bounds."""
        theta = np.linalg.lstsq(self.mapping, gains.vector() - self.base, rcond=None)[0]
        return np.clip(theta, self.lower, self.upper)


def tuning_problem(
    model: Model,
    initial: PidGains,
    *,
    objective: str = "itae",
    ms_max: float | None = 1.7,
    robust: bool = False,
    symmetric: bool = True,
    filters: bool = False,
    scenarios: tuple[Scenario, ...] | None = None,
    duration: float = 5.0,
    dt: float = 2e-3,
    motors: bool = True,
    effort_weight: float = 1.0,
    smoothness_weight: float = 0.05,
    bound_factor: float = 5.0,
    ms_points: int = 200,
    compile: bool = False,
) -> Problem:
    """The NLP of :func:`tune_pid` (cost and constraints as Functions of the scaled gains)."""
    layout = gain_layout()
    groups = decision_groups(symmetric=symmetric, filters=filters)
    values = initial.vector()
    mapping = np.zeros((len(GAIN_NAMES), len(groups)))
    base = values.copy()
    lower, upper = np.zeros(len(groups)), np.zeros(len(groups))
    for j, group in enumerate(groups):
        k = [layout.index(name) for name in group]
        start = float(np.mean(values[k]))
        term = group[0].rsplit("_", 1)[0]
        scale = start if start > 0 else _ZERO_SCALE.get(term, 1.0)
        base[k] = 0.0
        mapping[k, j] = scale
        lo = max(layout.lower[k].max(), start / bound_factor if start > 0 else 0.0)
        hi = min(layout.upper[k].min(), start * bound_factor if start > 0 else 4 * scale)
        lower[j], upper[j] = lo / scale, hi / scale
    plants = dispersions(model) if robust else None
    built = build_objective(
        model,
        initial,
        scenarios=scenarios,
        duration=duration,
        dt=dt,
        motors=motors,
        objective=objective,
        plants=plants,
        compile=compile,
    )
    simulation = SimulationFunction(built, base, mapping, (1.0, effort_weight, smoothness_weight))
    theta = ca.MX.sym("theta", len(groups))
    gains = ca.DM(base) + ca.DM(mapping) @ theta
    simulated = simulation(theta)
    cost = ca.Function("cost", [theta], [simulated[0]])
    system = linearize(model, trim(model), inputs="wrench")
    lag = _motor_lag(model, values) if motors else 0.0
    channels = hover_channels(system, initial, motor_lag=lag)
    # One soft-max over all scenarios and plants: one row, computed in the same reverse
    # sweep as the cost's gradient.
    g_parts, g_upper = [simulated[1]], [np.zeros(1)]
    labels = ("rotor-speed headroom / tilt soft-max excess (all scenarios)",)
    ms_function = None
    if ms_max is not None:
        if not ms_max > 1:
            raise ValueError(f"ms_max = {ms_max!r}: the sensitivity peak is at least 1; use > 1")
        sensitivity, s_labels, _ = input_sensitivity_function(
            channels, system, len(GAIN_NAMES), points=ms_points
        )
        g_parts.append(sensitivity(gains))
        ms_function = ca.Function("ms", [theta], [sensitivity(gains)])
        g_upper.append(np.full(len(s_labels), float(ms_max) / _MS_SAFETY))
        labels = labels + s_labels
    return Problem(
        groups,
        mapping,
        base,
        lower,
        upper,
        cost,
        simulation,
        ca.Function("constraint", [theta], [ca.vertcat(*g_parts)]),
        np.concatenate(g_upper),
        tuple(labels),
        channels,
        system,
        (effort_weight, smoothness_weight),
        ms_function,
    )


def _motor_lag(model: Model, gains: np.ndarray) -> float:
    """Time constant (s) of the closed motor-speed loop at hover: ``tau / (1 + motor_p)``."""
    system = linearize(model, trim(model), inputs="voltage")
    n = model.n_rotors
    tau = float(np.max(-1.0 / np.diag(system.A)[12 : 12 + n]))
    return tau / (1.0 + gains[GAIN_NAMES.index("motor_p")])
