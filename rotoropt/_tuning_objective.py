"""The tuning objective: scenarios flown on the nonlinear closed loop, as a Function of the gains.

Every scenario starts in hover and runs ``N`` outer periods of the PID closed loop
(:class:`rotoropt._closed_loop.ClosedLoop.period`) iterated with ``mapaccum``. A wrapper
around one period accumulates, at every physics step ``t_k`` (step ``dt``):

* tracking error ``e_k``: the position error over the step size (or, for a gust, over
  1 m) plus the wrapped yaw error over the yaw step (over 1 rad when the yaw is held);
  ``ITAE = sum t_k sqrt(e_k^2 + eps^2) dt`` (``eps`` = 1e-3 smooths ``|e|`` at 0 so the
  gradient exists) or ``ISE = sum e_k^2 dt``, both divided by the scenario duration;
* effort: ``sum ((Omega_k - Omega_hover) / Omega_max)^2 dt`` over the duration;
* smoothness: ``sum ((Omega_cmd_k - Omega_cmd_{k-1}) / Omega_max)^2`` over the steps;
* saturation and tilt: the rotor-speed commands are clipped by the allocation to
  ``[idle Omega_max, Omega_max]``, so the constraint is on the *headroom*: the normalised
  excesses ``Omega_cmd/Omega_max - (1 - h)``, ``(idle + h) - Omega_cmd/Omega_max`` and
  ``(1 - cos(tilt)) / (1 - cos(tilt_max)) - 1`` enter a Kreisselmeier-Steinhauser soft
  maximum ``(1/rho) log sum exp(rho excess)`` (``rho = 50``), an upper bound of the
  largest excess, one constraint per scenario and plant that must stay ``<= 0``.

Scenarios share one length so that one unrolled Function, mapped over scenarios and
plant parameter vectors (robust tuning), evaluates them all in one call.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ._allocation import hover_rotor_speeds
from ._closed_loop import ClosedLoop
from ._codegen import compile_function, compiler
from ._disturbances import Disturbances, Gust, Mismatch
from ._gains import GAIN_NAMES, PidGains
from ._model import Model
from ._pid import state_slices
from ._references import step

__all__ = ["Scenario", "TuningObjective", "build_objective", "default_scenarios", "dispersions"]

_EPS = 1e-3
_RHO = 50.0
_HEADROOM = 0.02
# -O1 keeps the cold compile of the large libraries (the unrolled loop and its reverse
# sweep) short: ~18 s for the 5 s scenarios, docs/tuning.md.
_FLAGS = ("-O1", "-ffp-contract=off", "-shared", "-fPIC")


@dataclass(frozen=True)
class Scenario:
    """One scenario of the objective: a step from hover and/or a gust, with a weight."""

    name: str
    target: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Position set point (NED, m) from hover at the origin."""
    yaw: float = 0.0
    """Yaw set point (rad) from yaw 0."""
    gust: Gust | None = None
    weight: float = 1.0

    @property
    def error_scale(self) -> float:
        """Position error normalisation (m): the step length, 1 m without a step."""
        return max(float(np.linalg.norm(self.target)), 1.0) if any(self.target) else 1.0

    @property
    def yaw_scale(self) -> float:
        return max(abs(self.yaw), 1.0) if self.yaw else 1.0


def default_scenarios() -> tuple[Scenario, ...]:
    """Steps of 1 m north, east and up, a 90 deg yaw step, a 3 m/s east gust in hover."""
    return (
        Scenario("step north", target=(1.0, 0.0, 0.0)),
        Scenario("step east", target=(0.0, 1.0, 0.0)),
        Scenario("step up", target=(0.0, 0.0, -1.0)),
        Scenario("yaw step", yaw=math.pi / 2),
        Scenario("gust", gust=Gust((2.0, 3.0, 0.0), start=0.5, duration=1.0), weight=2.0),
    )


def dispersions(model: Model) -> np.ndarray:
    """Plant parameter vectors (n_p, 4): nominal; mass and inertia +20 %; -20 %; kT -10 %."""
    layout = model.parameters
    t = np.zeros(1)
    cases = (
        Mismatch(),
        Mismatch(mass_scale=1.2, inertia_scale=1.2),
        Mismatch(mass_scale=0.8, inertia_scale=0.8),
        Mismatch(k_thrust_scale=0.9),
    )
    return np.column_stack(
        [Disturbances(mismatch=m).sample(t, layout).parameters[0] for m in cases]
    )


def _initial_state(loop: ClosedLoop, hover: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = loop.model.n_rotors
    x0 = np.zeros(loop.sizes.nx)
    if loop.motors:
        x0[12:] = hover
    xc0 = np.zeros(loop.sizes.nc)
    xc0[state_slices(n)["omega_cmd"]] = hover
    return x0, xc0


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
    acc = sym.sym("acc", 5)  # tracking, effort, smoothness, KS sum, time
    scale = sym.sym("scale", 2)  # position and yaw error normalisation
    omega_max = sym.sym("omega_max", s.n_rotors)
    hover = sym.sym("hover", s.n_rotors)
    x_next, xc_next, totals_next, log = period(*ins)
    max_tilt = gains[GAIN_NAMES.index("max_tilt")]
    idle = gains[GAIN_NAMES.index("idle")]
    state = log[layout["state"], :]
    command = log[layout["omega_cmd"], :] / omega_max
    speed = (state[12:, :] if loop.motors else log[layout["omega_cmd"], :]) / omega_max
    hover_fraction = hover / omega_max
    tracking, effort, ks, t = acc[0], acc[1], acc[3], acc[4]
    previous = xc[state_slices(s.n_rotors)["omega_cmd"]] / omega_max
    smooth = acc[2]
    tilt_cos_limit = 1 - ca.cos(max_tilt)
    for k in range(loop.steps):
        t = t + loop.dt
        column = state[:, k]
        position_error = ca.sumsqr(column[0:3] - ref[0:3]) / scale[0] ** 2
        yaw_error = ca.atan2(ca.sin(ref[9] - column[8]), ca.cos(ref[9] - column[8]))
        e2 = position_error + (yaw_error / scale[1]) ** 2
        if objective == "itae":
            tracking = tracking + t * ca.sqrt(e2 + _EPS**2) * loop.dt
        else:
            tracking = tracking + e2 * loop.dt
        effort = effort + ca.sumsqr(speed[:, k] - hover_fraction) * loop.dt
        smooth = smooth + ca.sumsqr(command[:, k] - previous)
        previous = command[:, k]
        tilt = (1 - ca.cos(column[6]) * ca.cos(column[7])) / tilt_cos_limit - 1
        excess = ca.vertcat(
            command[:, k] - (1 - _HEADROOM), (idle + _HEADROOM) - command[:, k], tilt
        )
        ks = ks + ca.sum1(ca.exp(_RHO * excess))
    acc_next = ca.vertcat(tracking, effort, smooth, ks, t)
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
    :func:`rotoropt._codegen.compile_function`, depends only on the loop's structure.
    """

    terms: ca.Function
    """``gains (n_g,) -> (tracking, effort, smoothness) (3,)``: weighted sums over scenarios
    and plants, each term averaged over the plants."""
    excess: ca.Function
    """``gains -> (n_scenarios * n_plants,)`` soft-max constraint excesses, ``<= 0`` wanted."""
    labels: tuple[str, ...]
    """Label of each entry of :attr:`excess`."""
    closed_loop: ClosedLoop = field(repr=False)
    scenarios: tuple[Scenario, ...]
    periods: int
    plants: np.ndarray = field(repr=False)
    cost: ca.Function = field(repr=False, default=None)
    """``(gains, term_weights (3,), *data) -> (J, headroom, terms (3,))`` with
    ``J = terms . term_weights`` and ``headroom`` the soft maximum of all excesses."""
    cost_gradient: ca.Function = field(repr=False, default=None)
    """Same inputs ``-> (J, headroom, terms, dJ/dgains (1, n_g), dheadroom/dgains (1, n_g))``."""
    data: tuple = field(repr=False, default=())
    """The numeric inputs after the gains and term weights (plants, states, references...)."""
    compiled: bool = False
    """True when :attr:`cost` and :attr:`cost_gradient` are compiled C libraries."""
    build_times: dict = field(default_factory=dict)
    """Seconds spent building and compiling (``build``, ``compile_cost``, ``compile_gradient``)."""

    def evaluate(self, gains, term_weights=(1.0, 1.0, 0.05)) -> tuple[float, float, np.ndarray]:
        """``(J, headroom soft-max, terms (3,))`` at the gain vector ``gains``."""
        out = self.cost(np.asarray(gains, float), np.asarray(term_weights, float), *self.data)
        return float(out[0]), float(out[1]), np.asarray(out[2], float).ravel()

    def gradient(self, gains, term_weights=(1.0, 1.0, 0.05)):
        """``(J, headroom, terms, dJ/dgains (n_g,), dheadroom/dgains (n_g,))``."""
        out = self.cost_gradient(
            np.asarray(gains, float), np.asarray(term_weights, float), *self.data
        )
        return (
            float(out[0]),
            float(out[1]),
            np.asarray(out[2], float).ravel(),
            np.asarray(out[3], float).ravel(),
            np.asarray(out[4], float).ravel(),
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
    compile: bool = False,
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
        The controller always uses the nominal parameters.
    parallel : str
        CasADi ``map`` parallelisation over scenarios and plants (``"serial"``, ``"thread"``).
    compile : bool
        Generate C code of :attr:`TuningObjective.cost` and
        :attr:`~TuningObjective.cost_gradient` and compile it with
        :func:`rotoropt._codegen.compile_function` (disk cache keyed by the code, so a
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
    x0, xc0 = _initial_state(loop, hover)
    n = model.n_rotors
    steps = loop.steps
    time = (np.arange(periods * steps) + 1) * loop.dt
    period_start = np.arange(periods) * loop.period_time
    refs, winds, scales = [], [], []
    for sc in scenarios:
        ref = step(sc.target, yaw=sc.yaw, start_yaw=0.0).sample(period_start).as_array()
        refs.append(ref.T)
        wind = sc.gust.wind(time) if sc.gust is not None else np.zeros((time.size, 3))
        winds.append(wind.reshape(periods, 3 * steps).T)
        scales.append([sc.error_scale, sc.yaw_scale])
    roll = _period_cost(loop, objective).mapaccum("unrolled", periods, 4)

    g = ca.MX.sym("gains", len(GAIN_NAMES))
    p = ca.MX.sym("p", nominal.size)
    pc = ca.MX.sym("p_ctrl", nominal.size)
    x_start = ca.MX.sym("x0", x0.size)
    xc_start = ca.MX.sym("xc0", xc0.size)
    ref = ca.MX.sym("ref", 11, periods)
    wind = ca.MX.sym("wind", 3 * steps, periods)
    scale = ca.MX.sym("scale", 2)
    w_max = ca.MX.sym("omega_max", n)
    w_hover = ca.MX.sym("hover", n)
    out = roll(
        x_start,
        xc_start,
        ca.DM.zeros(2),
        ca.DM.zeros(5),
        ref,
        g,
        p,
        pc,
        wind,
        ca.DM.ones(n),
        ca.DM.zeros(12 * loop.inner_per_outer),
        scale,
        w_max,
        w_hover,
    )
    acc = out[3][:, -1]
    total = periods * loop.period_time
    values = ca.vertcat(acc[0] / total, acc[1] / total, acc[2], ca.log(acc[3]) / _RHO)
    one = ca.Function(
        "scenario", [g, p, pc, x_start, xc_start, ref, wind, scale, w_max, w_hover], [values]
    )
    m = len(scenarios) * plants.shape[1]
    mapped = one.map(m, parallel)
    all_ref = np.hstack([r for r in refs for _ in range(plants.shape[1])])
    all_wind = np.hstack([w for w in winds for _ in range(plants.shape[1])])
    all_scale = np.column_stack([s for s in scales for _ in range(plants.shape[1])])
    all_p = np.tile(plants, (1, len(scenarios)))
    weights = np.repeat([sc.weight for sc in scenarios], plants.shape[1]) / plants.shape[1]
    data = (all_p, nominal, x0, xc0, all_ref, all_wind, all_scale, omega_max, hover, weights)

    # The generic Functions: scenario data as inputs.
    d_p = ca.MX.sym("plants", *all_p.shape)
    d_ref = ca.MX.sym("refs", *all_ref.shape)
    d_wind = ca.MX.sym("winds", *all_wind.shape)
    d_scale = ca.MX.sym("scales", *all_scale.shape)
    d_w = ca.MX.sym("weights", m)
    term_weights = ca.MX.sym("term_weights", 3)
    res = mapped(g, d_p, pc, x_start, xc_start, d_ref, d_wind, d_scale, w_max, w_hover)
    sums = res[0:3, :] @ d_w
    j = ca.dot(sums, term_weights)
    headroom = ca.logsumexp(res[3, :].T * _RHO) / _RHO
    inputs = [g, term_weights, d_p, pc, x_start, xc_start, d_ref, d_wind, d_scale, w_max]
    inputs += [w_hover, d_w]
    names = ["gains", "term_weights", "plants", "p_ctrl", "x0", "xc0", "refs", "winds"]
    names += ["scales", "omega_max", "hover", "weights"]
    cost = ca.Function(
        "tuning_cost", inputs, [j, headroom, sums], names, ["J", "headroom", "terms"]
    )
    jac = ca.jacobian(ca.vertcat(j, headroom), g)
    cost_gradient = ca.Function(
        "tuning_cost_grad",
        inputs,
        [j, headroom, sums, jac[0, :], jac[1, :]],
        names,
        ["J", "headroom", "terms", "dJ", "dheadroom"],
    )
    times = {"build": _time.perf_counter() - began}
    compiled = False
    if compile and model.symbol is ca.SX and compiler() is not None:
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
        ca.DM(nominal),
        ca.DM(x0),
        ca.DM(xc0),
        ca.DM(all_ref),
        ca.DM(all_wind),
        ca.DM(all_scale),
        ca.DM(omega_max),
        ca.DM(hover),
    )
    terms = results[0:3, :] @ ca.DM(weights)
    labels = tuple(
        f"headroom {sc.name} (plant {j})" for sc in scenarios for j in range(plants.shape[1])
    )
    return TuningObjective(
        terms=ca.Function("terms", [g], [terms], ["gains"], ["terms"]),
        excess=ca.Function("excess", [g], [results[3, :].T], ["gains"], ["excess"]),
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
