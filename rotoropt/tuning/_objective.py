"""The tuning objective: scenarios flown on the nonlinear closed loop, as a Function of the gains.

Every scenario (:mod:`rotoropt.tuning._scenarios`) starts in hover at the start of its
reference, like :func:`rotoropt.fly`, and runs ``N`` outer periods of the PID closed loop
(:class:`rotoropt.sim._closed_loop.ClosedLoop.period`) iterated with ``mapaccum``. A wrapper
around one period accumulates, at every physics step ``t_k`` (step ``dt``):

* tracking error ``e_k``: the position error over the scenario's error scale (the step
  size, 1 m for a gust, 2 cm or 0.25 m for the circles) plus the wrapped yaw error over the yaw
  step (over 1 rad when the yaw is held), counted from the scenario's ``track_after``
  time ``t_0`` on: ``ITAE = sum (t_k - t_0) sqrt(e_k^2 + eps^2) dt`` (``eps`` = 1e-3
  smooths ``|e|`` at 0 so the gradient exists) or ``ISE = sum e_k^2 dt``, both divided
  by the scenario duration;
* effort: ``sum ((Omega_k - Omega_hover) / Omega_max)^2 dt`` over the duration;
* smoothness: ``sum ((Omega_cmd_k - Omega_cmd_{k-1}) / Omega_max)^2`` over the steps;
* saturation and tilt: the rotor-speed commands are clipped by the allocation to
  ``[idle Omega_max, Omega_max]``; the excesses over the *headroom* ``h`` (2 %),
  ``Omega_cmd/Omega_max - (1 - h)`` and ``(idle + h) - Omega_cmd/Omega_max`` (over ``h``,
  so 1 is the clip), and of the tilt ``(1 - cos(tilt)) / (1 - cos(tilt_max)) - 1`` give the
  smooth cost term ``sum max(excess, 0)^2 dt`` over the duration. The same excesses (not
  divided by ``h``) enter a Kreisselmeier-Steinhauser soft maximum
  ``(1/rho) log sum exp(rho excess)`` (``rho = 50``), an upper bound of the largest excess
  per scenario and plant, reported (``<= 0``: never within 2 % of a limit) but no longer a
  constraint: a soft maximum over thousands of instants moves its argmax from instant to
  instant as the gains change, and ipopt stalled on it (docs/tuning.md, "Convergence").

Scenarios share one length so that one unrolled Function, mapped over scenarios and
plant parameter vectors (robust tuning, a scenario's own mismatch), evaluates them all in
one call; a scenario's initial states, reference, wind and plant are inputs of that call.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from rotoropt._util.codegen import compile_function, compiler
from rotoropt.analysis._allocation import hover_rotor_speeds
from rotoropt.model._model import Model
from rotoropt.physics._rigid_body import N_BODY_STATES
from rotoropt.pid._gains import GAIN_NAMES, PidGains
from rotoropt.pid._law import state_slices
from rotoropt.sim._closed_loop import ClosedLoop
from rotoropt.sim._setup import initial_controller_state, initial_state, start_row
from rotoropt.tuning._scenarios import (
    Scenario,
    controller_factors,
    default_scenarios,
    dispersions,
    plant_factors,
)

__all__ = ["Scenario", "TuningObjective", "build_objective", "default_scenarios", "dispersions"]
# Scenario, default_scenarios and dispersions live in _tuning_scenarios (re-exported).

_EPS = 1e-3
_RHO = 50.0
_HEADROOM = 0.02
TERMS = 4
"""Cost terms: tracking, effort, smoothness, saturation."""
DEFAULT_TERM_WEIGHTS = (1.0, 1.0, 0.05, 1.0)
# -O1 keeps the cold compile of the large libraries (the unrolled loop and its reverse
# sweep) short: ~18 s for the 5 s scenarios, docs/tuning.md.
_FLAGS = ("-O1", "-ffp-contract=off", "-shared", "-fPIC")


def _initial_states(
    loop: ClosedLoop, scenario: Scenario, hover: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Plant and controller state: hover at the reference's start, as :func:`rotoropt.fly`
    starts (the previous acceleration feed-forward is the reference's at t = 0)."""
    path = scenario.path()
    row = start_row(path, np.asarray(path.sample(np.zeros(1)).as_array(), float)[0])
    x0 = initial_state(loop.model, None, row, loop.motors)
    return x0, initial_controller_state(loop, x0, row, hover)


def _period_cost(loop: ClosedLoop, objective: str) -> ca.Function:
    """One period plus the accumulated cost terms and soft-max sums of one scenario.

    The vehicle's numbers (``omega_max``, hover speeds) are inputs, not constants, so the
    generated code, and its compiled library, depend only on the structure of the loop.
    """
    period = loop.period
    sym = loop.model.symbol
    s = loop.sizes
    layout = loop.log_layout()
    ins = [sym.sym(period.name_in(k), period.sparsity_in(k)) for k in range(period.n_in())]
    x, xc, totals, ref, gains, p, pc, wind, health, noise = ins
    acc = sym.sym("acc", 6)  # tracking, effort, smoothness, saturation, KS sum, time
    scale = sym.sym("scale", 3)  # position and yaw error normalisation, tracking start (s)
    omega_max = sym.sym("omega_max", s.n_rotors)
    hover = sym.sym("hover", s.n_rotors)
    x_next, xc_next, totals_next, log = period(*ins)
    max_tilt = gains[GAIN_NAMES.index("max_tilt")]
    idle = gains[GAIN_NAMES.index("idle")]
    state = log[layout["state"], :]
    command = log[layout["omega_cmd"], :] / omega_max
    speed = (state[12:, :] if loop.motors else log[layout["omega_cmd"], :]) / omega_max
    hover_fraction = hover / omega_max
    tracking, effort, smooth, saturation, ks, t = (acc[k] for k in range(6))
    previous = xc[state_slices(s.n_rotors)["omega_cmd"]] / omega_max
    tilt_cos_limit = 1 - ca.cos(max_tilt)
    for k in range(loop.steps):
        t = t + loop.dt
        column = state[:, k]
        # The reference row is the one at the period's start; within the period the
        # reference moves on with its velocity and acceleration (and yaw rate), so a moving
        # reference is not charged its own motion (exact for steps, O(jerk tau^3) else).
        tau = (k + 1) * loop.dt
        target = ref[0:3] + tau * ref[3:6] + 0.5 * tau**2 * ref[6:9]
        position_error = ca.sumsqr(column[0:3] - target) / scale[0] ** 2
        yaw_target = ref[9] + tau * ref[10]
        yaw_error = ca.atan2(ca.sin(yaw_target - column[8]), ca.cos(yaw_target - column[8]))
        e2 = position_error + (yaw_error / scale[1]) ** 2
        counted = t - scale[2] > -1e-9 * loop.dt  # 0 before the tracking start
        if objective == "itae":
            weight = ca.fmax(t - scale[2], 0)
            tracking = tracking + counted * weight * ca.sqrt(e2 + _EPS**2) * loop.dt
        else:
            tracking = tracking + counted * e2 * loop.dt
        effort = effort + ca.sumsqr(speed[:, k] - hover_fraction) * loop.dt
        smooth = smooth + ca.sumsqr(command[:, k] - previous)
        previous = command[:, k]
        tilt = (1 - ca.cos(column[6]) * ca.cos(column[7])) / tilt_cos_limit - 1
        excess = ca.vertcat(
            command[:, k] - (1 - _HEADROOM), (idle + _HEADROOM) - command[:, k], tilt
        )
        ks = ks + ca.sum1(ca.exp(_RHO * excess))
        # The smooth saturation term: rotor excesses in units of the headroom (1 = at the
        # allocation's clip), the tilt's as it is; squared above 0 (C1 in the gains).
        scaled = ca.vertcat(excess[: 2 * s.n_rotors] / _HEADROOM, tilt)
        saturation = saturation + ca.sumsqr(ca.fmax(scaled, 0)) * loop.dt
    acc_next = ca.vertcat(tracking, effort, smooth, saturation, ks, t)
    return ca.Function(
        "tuning_period",
        [x, xc, totals, acc, ref, gains, p, pc, wind, health, noise, scale, omega_max, hover],
        [x_next, xc_next, totals_next, acc_next],
        {"cse": True},
    )


@dataclass(frozen=True)
class TuningObjective:
    """The unrolled scenarios as CasADi Functions of the full gain vector.

    :attr:`terms` and :attr:`excess` are symbolic (differentiate or embed them);
    :meth:`evaluate` and :meth:`gradient` are the numeric route of the tuner, through
    :attr:`cost` and :attr:`cost_gradient`, which take the scenario data as inputs
    (:attr:`data`) so that their C code, compiled once and cached on disk by
    :func:`rotoropt._util.codegen.compile_function`, depends only on the loop's structure.
    """

    terms: ca.Function
    """``gains (n_g,) -> (tracking, effort, smoothness, saturation) (4,)``: weighted sums
    over scenarios and plants, each term averaged over the plants."""
    excess: ca.Function
    """``gains -> (n_scenarios * n_plants,)`` soft-max headroom / tilt excesses (``<= 0``: the
    rotor commands kept 2 % from their limits and the tilt within ``max_tilt``); reported,
    not constrained."""
    labels: tuple[str, ...]
    """Label of each entry of :attr:`excess`."""
    closed_loop: ClosedLoop = field(repr=False)
    scenarios: tuple[Scenario, ...]
    periods: int
    plants: np.ndarray = field(repr=False)
    cost: ca.Function = field(repr=False, default=None)
    """``(gains, term_weights (4,), *data) -> (J, headroom, terms (4,))`` with
    ``J = terms . term_weights`` and ``headroom`` the soft maximum of all excesses."""
    cost_gradient: ca.Function = field(repr=False, default=None)
    """Same inputs ``-> (J, headroom, terms, dJ/dgains (1, n_g))``."""
    data: tuple = field(repr=False, default=())
    """The numeric inputs after the gains and term weights (plants, states, references...)."""
    compiled: bool = False
    """True when :attr:`cost` and :attr:`cost_gradient` are compiled C libraries."""
    build_times: dict = field(default_factory=dict)
    """Seconds spent building and compiling (``build``, ``compile_cost``, ``compile_gradient``)."""

    def evaluate(self, gains, term_weights=DEFAULT_TERM_WEIGHTS) -> tuple[float, float, np.ndarray]:
        """``(J, headroom soft-max, terms (4,))`` at the gain vector ``gains``."""
        out = self.cost(np.asarray(gains, float), np.asarray(term_weights, float), *self.data)
        return float(out[0]), float(out[1]), np.asarray(out[2], float).ravel()

    def gradient(self, gains, term_weights=DEFAULT_TERM_WEIGHTS):
        """``(J, headroom, terms, dJ/dgains (n_g,))``."""
        out = self.cost_gradient(
            np.asarray(gains, float), np.asarray(term_weights, float), *self.data
        )
        return (
            float(out[0]),
            float(out[1]),
            np.asarray(out[2], float).ravel(),
            np.asarray(out[3], float).ravel(),
        )


def build_objective(
    model: Model,
    gains: PidGains,
    *,
    scenarios: tuple[Scenario, ...] | None = None,
    duration: float = 5.0,
    dt: float = 2e-3,
    motors: bool = True,
    objective: str = "itae",
    plants: np.ndarray | None = None,
    parallel: str = "serial",
    compiled: bool = False,
) -> TuningObjective:
    """Unroll the scenarios on the closed loop of ``model`` as Functions of the gains.

    Parameters
    ----------
    model : Model
    gains : PidGains
        Fixes the loop rates (the vector itself is the Functions' input).
    scenarios : tuple of Scenario, optional
        :func:`default_scenarios` by default.
    duration : float, s
        Length of every scenario (rounded to whole outer periods).
    dt : float, s
        Physics step (the closed loop's Heun step); 2 ms = 500 Hz by default.
    motors : bool
        Motor dynamics in the plant (the closed loop's speed loop) or ideal actuators.
    objective : {"itae", "ise"}
    plants : (n_p, m) array, optional
        Plant parameter vectors flown together (robust tuning); the nominal one by default.
        The controller uses the nominal parameters (without drag for a scenario without
        ``aero``).
    parallel : str
        CasADi ``map`` parallelisation over scenarios and plants (``"serial"``, ``"thread"``).
    compiled : bool
        Generate C code of :attr:`TuningObjective.cost` and
        :attr:`~TuningObjective.cost_gradient` and compile it with
        :func:`rotoropt._util.codegen.compile_function` (disk cache keyed by the code, so a
        second run loads the libraries without compiling); otherwise, or without a C
        compiler, the CasADi virtual machines evaluate them.
    """
    if objective not in ("itae", "ise"):
        raise ValueError(f"objective = {objective!r}: choose 'itae' or 'ise'")
    scenarios = default_scenarios() if scenarios is None else tuple(scenarios)
    if not scenarios:
        raise ValueError("scenarios is empty: give at least one Scenario")
    began = _time.perf_counter()
    loop = ClosedLoop.for_gains(model, gains, dt=dt, motors=motors, log=True)
    periods = max(1, int(round(duration / loop.period_time)))
    nominal = model.parameters.values
    plants = nominal[:, None] if plants is None else np.asarray(plants, dtype=float)
    if plants.ndim != 2 or plants.shape[0] != nominal.size:
        raise ValueError(
            f"plants must be ({nominal.size}, m) parameter vectors, got {plants.shape}"
        )
    hover = hover_rotor_speeds(model)
    omega_max = np.asarray(model.omega_max, float).ravel()
    n = model.n_rotors
    steps = loop.steps
    # The wind acts over each physics step from its start (as rotoropt.fly samples it).
    time = np.arange(periods * steps) * loop.dt
    period_start = np.arange(periods) * loop.period_time
    refs, winds, scales, starts, factors, ctrl = [], [], [], [], [], []
    for sc in scenarios:
        refs.append(np.asarray(sc.path().sample(period_start).as_array(), float).T)
        winds.append(sc.wind_at(time).reshape(periods, 3 * steps).T)
        scales.append([sc.error_scale, sc.yaw_scale, sc.track_after])
        starts.append(_initial_states(loop, sc, hover))
        factors.append(plant_factors(model, sc))
        ctrl.append(nominal * controller_factors(model, sc))
    roll = _period_cost(loop, objective).mapaccum("unrolled", periods, 4)

    g = ca.MX.sym("gains", len(GAIN_NAMES))
    p = ca.MX.sym("p", nominal.size)
    pc = ca.MX.sym("p_ctrl", nominal.size)
    x_start = ca.MX.sym("x0", loop.sizes.nx)
    xc_start = ca.MX.sym("xc0", loop.sizes.nc)
    ref = ca.MX.sym("ref", 11, periods)
    wind = ca.MX.sym("wind", 3 * steps, periods)
    scale = ca.MX.sym("scale", 3)
    w_max = ca.MX.sym("omega_max", n)
    w_hover = ca.MX.sym("hover", n)
    out = roll(
        x_start,
        xc_start,
        ca.DM.zeros(2),
        ca.DM.zeros(6),
        ref,
        g,
        p,
        pc,
        wind,
        ca.DM.ones(n),
        ca.DM.zeros(N_BODY_STATES * loop.inner_per_outer),
        scale,
        w_max,
        w_hover,
    )
    acc = out[3][:, -1]
    total = periods * loop.period_time
    values = ca.vertcat(acc[0] / total, acc[1] / total, acc[2], acc[3] / total)
    values = ca.vertcat(values, ca.log(acc[4]) / _RHO)
    one = ca.Function(
        "scenario", [g, p, pc, x_start, xc_start, ref, wind, scale, w_max, w_hover], [values]
    )
    m = len(scenarios) * plants.shape[1]
    mapped = one.map(m, parallel)
    k_plants = plants.shape[1]
    all_ref = np.hstack([r for r in refs for _ in range(k_plants)])
    all_wind = np.hstack([w for w in winds for _ in range(k_plants)])
    all_scale = np.column_stack([s for s in scales for _ in range(k_plants)])
    all_x0 = np.column_stack([x for x, _ in starts for _ in range(k_plants)])
    all_xc0 = np.column_stack([xc for _, xc in starts for _ in range(k_plants)])
    # A scenario's mismatch (and drag switch) scales every plant of the dispersion set.
    all_p = np.hstack([plants * f[:, None] for f in factors])
    # The controller's model per flight: nominal, without drag where the scenario has none.
    all_pc = np.column_stack([c for c in ctrl for _ in range(k_plants)])
    weights = np.repeat([sc.weight for sc in scenarios], k_plants) / k_plants
    data = (all_p, all_pc, all_x0, all_xc0, all_ref, all_wind, all_scale, omega_max, hover)
    data = data + (weights,)

    # The generic Functions: scenario data as inputs.
    d_p = ca.MX.sym("plants", *all_p.shape)
    d_pc = ca.MX.sym("p_ctrls", *all_pc.shape)
    d_ref = ca.MX.sym("refs", *all_ref.shape)
    d_wind = ca.MX.sym("winds", *all_wind.shape)
    d_scale = ca.MX.sym("scales", *all_scale.shape)
    d_x0 = ca.MX.sym("x0s", *all_x0.shape)
    d_xc0 = ca.MX.sym("xc0s", *all_xc0.shape)
    d_w = ca.MX.sym("weights", m)
    term_weights = ca.MX.sym("term_weights", TERMS)
    res = mapped(g, d_p, d_pc, d_x0, d_xc0, d_ref, d_wind, d_scale, w_max, w_hover)
    sums = res[0:TERMS, :] @ d_w
    j = ca.dot(sums, term_weights)
    headroom = ca.logsumexp(res[TERMS, :].T * _RHO) / _RHO
    inputs = [g, term_weights, d_p, d_pc, d_x0, d_xc0, d_ref, d_wind, d_scale, w_max]
    inputs += [w_hover, d_w]
    names = ["gains", "term_weights", "plants", "p_ctrl", "x0", "xc0", "refs", "winds"]
    names += ["scales", "omega_max", "hover", "weights"]
    cost = ca.Function(
        "tuning_cost", inputs, [j, headroom, sums], names, ["J", "headroom", "terms"]
    )
    # One adjoint seed (the cost only): the headroom soft maximum is reported, not
    # constrained, so its gradient is not needed; a second seed doubled the generated code
    # and the reverse sweep (docs/tuning.md, "Speed").
    cost_gradient = ca.Function(
        "tuning_cost_grad",
        inputs,
        [j, headroom, sums, ca.jacobian(j, g)],
        names,
        ["J", "headroom", "terms", "dJ"],
    )
    times = {"build": _time.perf_counter() - began}
    compiled = False
    if compiled and model.symbol is ca.SX and compiler() is not None:
        timings: dict = {}
        cost = compile_function(cost, flags=_FLAGS, timings=timings)
        times["compile_cost"] = timings["generate"] + timings["compile"] + timings["load"]
        cost_gradient = compile_function(cost_gradient, flags=_FLAGS, timings=timings)
        times["compile_gradient"] = timings["generate"] + timings["compile"] + timings["load"]
        compiled = True

    # Symbolic Functions of the gains alone (tests, embedding in other expressions).
    results = mapped(
        g,
        ca.DM(all_p),
        ca.DM(all_pc),
        ca.DM(all_x0),
        ca.DM(all_xc0),
        ca.DM(all_ref),
        ca.DM(all_wind),
        ca.DM(all_scale),
        ca.DM(omega_max),
        ca.DM(hover),
    )
    terms = results[0:TERMS, :] @ ca.DM(weights)
    labels = tuple(f"headroom {sc.name} (plant {j})" for sc in scenarios for j in range(k_plants))
    return TuningObjective(
        terms=ca.Function("terms", [g], [terms], ["gains"], ["terms"]),
        excess=ca.Function("excess", [g], [results[TERMS, :].T], ["gains"], ["excess"]),
        labels=labels,
        closed_loop=loop,
        scenarios=scenarios,
        periods=periods,
        plants=plants,
        cost=cost,
        cost_gradient=cost_gradient,
        data=data,
        compiled=compiled,
        build_times=times,
    )
