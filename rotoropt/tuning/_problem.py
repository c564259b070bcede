"""The NLP of :func:`rotoropt.tune_pid`: decision variables, cost and constraints.

Decision variables are groups of gains (:func:`decision_groups`), log-gains over their
initial values (the D terms, 0 by default, scaled linearly); :func:`tuning_problem` builds
the scenario cost (:mod:`rotoropt.tuning._objective`, wrapped for ipopt by
:class:`rotoropt.tuning._function.SimulationFunction`) and the ``|S_ii(j w)| <= Ms_max``
constraints of every actuator channel broken at the plant input with the whole cascade
closed (:mod:`rotoropt.pid._margins_input`) as CasADi Functions of the decision vector.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from rotoropt.analysis._linearise import linearize
from rotoropt.analysis._trim import trim
from rotoropt.model._model import Model
from rotoropt.physics._rigid_body import N_BODY_STATES
from rotoropt.pid._gains import GAIN_NAMES, PidGains, gain_layout
from rotoropt.pid._margins import hover_channels
from rotoropt.pid._margins_input import input_sensitivity
from rotoropt.tuning._function import SimulationFunction
from rotoropt.tuning._objective import build_objective, dispersions
from rotoropt.tuning._options import TuningOptions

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
    """The tuning NLP over the decision vector ``theta``: ``gains = base + mapping u(theta)``,
    ``u_j = exp(theta_j)`` for a log-gain (``log[j]``), ``theta_j`` otherwise."""

    groups: tuple[tuple[str, ...], ...]
    mapping: np.ndarray  # (n_gains, n_theta)
    base: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    cost: ca.Function  # theta -> J
    simulation: SimulationFunction  # theta -> J, numeric, cached
    constraint: ca.Function | None  # theta -> |S_in| on the grid; None without ms_max
    upper_g: np.ndarray
    labels: tuple[str, ...]
    channels: tuple
    system: object
    options: TuningOptions
    log: np.ndarray  # (n_theta,) bool

    @property
    def weights(self) -> tuple[float, ...]:
        """Weights of effort, smoothness and saturation (tracking has weight 1)."""
        return self.options.term_weights[1:]

    @property
    def constraint_ms(self) -> ca.Function | None:
        """``theta -> |S_in|`` on the frequency grid (no simulation), or None."""
        return self.constraint

    def gains(self, theta) -> np.ndarray:
        return self.simulation.gains(theta)

    def theta_of(self, gains: PidGains) -> np.ndarray:
        """The decision vector closest to ``gains`` (least squares), clipped to the bounds."""
        u = np.linalg.lstsq(self.mapping, gains.vector() - self.base, rcond=None)[0]
        theta = np.where(self.log, np.log(np.maximum(u, 1e-300)), u)
        return np.clip(theta, self.lower, self.upper)


def tuning_problem(
    model: Model, initial: PidGains, options: TuningOptions | None = None, **overrides
) -> Problem:
    """The NLP of :func:`tune_pid` (cost and constraints as Functions of ``theta``).

    ``options`` (:class:`TuningOptions`, the defaults if None) with ``overrides`` by name.
    Gains with a positive default are log-gains ``theta = log(g / g_default)`` bounded to
    ``+-log(bound_factor)`` (and the layout bounds): a factor of 2 up or down is the same
    step, so the variables are scaled alike whatever the gain's magnitude; gains whose
    default is 0 (the D terms) are ``g / scale`` in ``[0, 4]``.
    """
    options = (options or TuningOptions()).with_overrides(**overrides)
    groups = decision_groups(symmetric=options.symmetric, filters=options.filters)
    values = initial.vector()
    mapping, base, lower, upper, log = _decision_layout(groups, values, options.bound_factor)
    built = build_objective(
        model,
        initial,
        scenarios=options.scenarios,
        duration=options.duration,
        dt=options.dt,
        motors=options.motors,
        objective=options.objective,
        plants=dispersions(model) if options.robust else None,
        compiled=options.compiled,
    )
    simulation = SimulationFunction(built, base, mapping, options.term_weights, log)
    theta = ca.MX.sym("theta", len(groups))
    cost = ca.Function("cost", [theta], [simulation(theta)])
    system = linearize(model, trim(model), inputs="wrench")
    lag = _motor_lag(model, values) if options.motors else 0.0
    channels = hover_channels(system, initial, motor_lag=lag)
    constraint, g_upper, labels = _ms_constraint(channels, system, base, mapping, log, options)
    return Problem(
        groups,
        mapping,
        base,
        lower,
        upper,
        cost,
        simulation,
        constraint,
        g_upper,
        tuple(labels),
        channels,
        system,
        options,
        log,
    )


def _decision_layout(groups, values: np.ndarray, factor: float) -> tuple:
    """``(mapping, base, lower, upper, log)`` of the decision vector: one column of
    ``mapping`` per group, its scale the group's initial value (log-gain) or
    :data:`_ZERO_SCALE` (a gain at 0), bounded by ``factor`` and the layout bounds."""
    layout = gain_layout()
    mapping = np.zeros((len(GAIN_NAMES), len(groups)))
    base = values.copy()
    lower, upper = np.zeros(len(groups)), np.zeros(len(groups))
    log = np.zeros(len(groups), bool)
    for j, group in enumerate(groups):
        k = [layout.index(name) for name in group]
        start = float(np.mean(values[k]))
        term = group[0].rsplit("_", 1)[0]
        scale = start if start > 0 else _ZERO_SCALE.get(term, 1.0)
        base[k] = 0.0
        mapping[k, j] = scale
        lo = max(layout.lower[k].max(), start / factor if start > 0 else 0.0)
        hi = min(layout.upper[k].min(), start * factor if start > 0 else 4 * scale)
        if start > 0:
            log[j] = True
            lower[j], upper[j] = np.log(lo / scale), np.log(hi / scale)
        else:
            lower[j], upper[j] = lo / scale, hi / scale
    return mapping, base, lower, upper, log


def _ms_constraint(channels, system, base, mapping, log, options: TuningOptions) -> tuple:
    """``(theta -> |S_in| on the grid, upper bounds, labels)``, or ``(None, [], ())``
    without ``ms_max``.

    An MX Function of theta (the gain mapping and the log-gains' ``exp`` inlined) whose
    loop transfer functions are row vectors over the frequency grid
    (:func:`rotoropt.pid._margins_input.input_sensitivity`): ipopt's constraint Jacobian of
    16 columns builds in milliseconds."""
    if options.ms_max is None:
        return None, np.zeros(0), ()
    n = mapping.shape[1]
    theta = ca.MX.sym("theta", n)
    unscaled = ca.vertcat(*[ca.exp(theta[j]) if log[j] else theta[j] for j in range(n)])
    gains = ca.DM(base) + ca.DM(mapping) @ unscaled
    sensitivity, labels, _ = input_sensitivity(channels, system, gains, points=options.ms_points)
    constraint = ca.Function("ms", [theta], [sensitivity])
    return constraint, np.full(len(labels), float(options.ms_max) / _MS_SAFETY), labels


def _motor_lag(model: Model, gains: np.ndarray) -> float:
    """Time constant (s) of the closed motor-speed loop at hover: ``tau / (1 + motor_p)``."""
    system = linearize(model, trim(model), inputs="voltage")
    n = model.n_rotors
    tau = float(np.max(-1.0 / np.diag(system.A)[N_BODY_STATES : N_BODY_STATES + n]))
    return tau / (1.0 + gains[GAIN_NAMES.index("motor_p")])
