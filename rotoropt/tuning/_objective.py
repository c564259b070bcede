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
from rotoropt.model._model import Model
from rotoropt.pid._gains import GAIN_NAMES, PidGains
from rotoropt.sim._closed_loop import ClosedLoop
from rotoropt.tuning._flights import DATA_NAMES, scenario_data
from rotoropt.tuning._halves import Halves, part_functions
from rotoropt.tuning._period import ACCUMULATED, RHO, period_cost
from rotoropt.tuning._scenarios import (
    Scenario,
    default_scenarios,
    dispersions,
)

__all__ = ["Scenario", "TuningObjective", "build_objective", "default_scenarios", "dispersions"]
# Scenario, default_scenarios and dispersions live in _tuning_scenarios (re-exported).

TERMS = 4
"""Cost terms: tracking, effort, smoothness, saturation."""
DEFAULT_TERM_WEIGHTS = (1.0, 1.0, 0.05, 1.0)
# -O1 keeps the cold compile of the period and its reverse sweep short (0.66 MB of C,
# docs/tuning.md, "Speed").
_FLAGS = ("-O1", "-ffp-contract=off", "-shared", "-fPIC")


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
    halves: Halves | None = field(repr=False, default=None)
    """The numeric route of :meth:`evaluate` and :meth:`gradient`: the flights in two
    halves, the second in a forked process (:mod:`rotoropt.tuning._halves`)."""

    def _halves(self, kind: str, gains, term_weights) -> tuple:
        g, w = np.asarray(gains, float), np.asarray(term_weights, float)
        outs = self.halves(kind, g, w)
        sums = sum(out[0].ravel() for out in outs)
        excess = np.concatenate([out[1].ravel() for out in outs])
        headroom = float(np.logaddexp.reduce(RHO * excess) / RHO)
        return float(np.dot(sums, w)), headroom, sums, outs

    def evaluate(self, gains, term_weights=DEFAULT_TERM_WEIGHTS) -> tuple[float, float, np.ndarray]:
        """``(J, headroom soft-max, terms (4,))`` at the gain vector ``gains``."""
        if self.halves is not None:
            return self._halves("cost", gains, term_weights)[:3]
        out = self.cost(np.asarray(gains, float), np.asarray(term_weights, float), *self.data)
        return float(out[0]), float(out[1]), np.asarray(out[2], float).ravel()

    def gradient(self, gains, term_weights=DEFAULT_TERM_WEIGHTS):
        """``(J, headroom, terms, dJ/dgains (n_g,))``."""
        if self.halves is not None:
            j, headroom, sums, outs = self._halves("gradient", gains, term_weights)
            return j, headroom, sums, sum(out[2].ravel() for out in outs)
        out = self.cost_gradient(
            np.asarray(gains, float), np.asarray(term_weights, float), *self.data
        )
        return (
            float(out[0]),
            float(out[1]),
            np.asarray(out[2], float).ravel(),
            np.asarray(out[3], float).ravel(),
        )

    def close(self) -> None:
        """Stop the process evaluating the second half of the flights (if any)."""
        if self.halves is not None:
            self.halves.close()


def _period_function(loop: ClosedLoop, objective: str, compiled: bool, times: dict):
    """The period with its cost terms, compiled with its reverse derivative when asked
    (and a C compiler exists); ``(function, is_compiled)``.

    Only the period is compiled, not the unrolled scenarios: its code depends on the loop's
    structure alone (not on the duration, the scenarios or the vehicle's numbers), so one
    cached library serves every tuning of that structure, and the unrolling (an MX
    ``mapaccum`` of the loaded library, with its reverse sweep) costs no compile."""
    period = period_cost(loop, objective)
    if not (compiled and loop.model.symbol is ca.SX and compiler() is not None):
        return period, False
    timings: dict = {}
    loaded = compile_function(period, flags=_FLAGS, timings=timings, reverse=True)
    times["compile"] = timings["generate"] + timings["compile"] + timings["load"]
    return loaded, True


def _scenario_function(period: ca.Function, loop: ClosedLoop, periods: int) -> ca.Function:
    """One flight: ``(gains, p, p_ctrl, x0, xc0, ref, wind, scale, omega_max, hover) ->
    (tracking, effort, smoothness, saturation, soft-max excess)``, ``periods`` periods."""
    n = loop.model.n_rotors
    roll = period.mapaccum("unrolled", periods, 3)
    ins = [
        ca.MX.sym("gains", len(GAIN_NAMES)),
        ca.MX.sym("p", loop.sizes.n_params),
        ca.MX.sym("p_ctrl", loop.sizes.n_params),
        ca.MX.sym("x0", loop.sizes.nx),
        ca.MX.sym("xc0", loop.sizes.nc),
        ca.MX.sym("ref", 11, periods),
        ca.MX.sym("wind", 3 * loop.steps, periods),
        ca.MX.sym("scale", 3),
        ca.MX.sym("omega_max", n),
        ca.MX.sym("hover", n),
    ]
    g, p, pc, x0, xc0, ref, wind, scale, w_max, w_hover = ins
    start = (x0, xc0, ca.DM.zeros(len(ACCUMULATED)))
    out = roll(*start, ref, g, p, pc, wind, scale, w_max, w_hover)
    acc = out[2][:, -1]
    total = periods * loop.period_time
    values = ca.vertcat(acc[0] / total, acc[1] / total, acc[2], acc[3] / total)
    return ca.Function("scenario", ins, [ca.vertcat(values, ca.log(acc[4]) / RHO)])


def _cost_functions(one: ca.Function, data: dict, parallel: str) -> tuple:
    """``(cost, cost_gradient)`` over all flights, the scenario data as inputs; the flights
    are mapped (``parallel``: CasADi's ``"serial"`` or ``"thread"``, 2 threads)."""
    m = data["weights"].size
    mapped = one.map(m, parallel, 2) if parallel == "thread" else one.map(m, parallel)
    g = ca.MX.sym("gains", len(GAIN_NAMES))
    term_weights = ca.MX.sym("term_weights", TERMS)
    symbols = [ca.MX.sym(name, *np.atleast_2d(data[name].T).T.shape) for name in DATA_NAMES]
    weights = ca.MX.sym("weights", m)
    res = mapped(g, *symbols)
    sums = res[0:TERMS, :] @ weights
    j = ca.dot(sums, term_weights)
    headroom = ca.logsumexp(res[TERMS, :].T * RHO) / RHO
    inputs = [g, term_weights, *symbols, weights]
    names = ["gains", "term_weights", *DATA_NAMES, "weights"]
    cost = ca.Function(
        "tuning_cost", inputs, [j, headroom, sums], names, ["J", "headroom", "terms"]
    )
    # One adjoint seed (the cost only): the headroom soft maximum is reported, not
    # constrained, so its gradient is not needed.
    dj = ca.jtimes(j, g, ca.MX.ones(1), True).T
    cost_gradient = ca.Function(
        "tuning_cost_grad",
        inputs,
        [j, headroom, sums, dj],
        names,
        ["J", "headroom", "terms", "dJ"],
    )
    return cost, cost_gradient, mapped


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
    parallel: str = "thread",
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
        CasADi ``map`` parallelisation over scenarios and plants: ``"thread"`` (2 threads,
        the default) or ``"serial"``.
    compiled : bool
        Compile the period (:func:`_period_cost`) and its reverse derivative to C with
        :func:`rotoropt._util.codegen.compile_function` (disk cache keyed by the code, so a
        second run loads the library without compiling); otherwise, or without a C
        compiler, CasADi's SX virtual machine evaluates it.
    """
    if objective not in ("itae", "ise"):
        raise ValueError(f"objective = {objective!r}: choose 'itae' or 'ise'")
    if parallel not in ("serial", "thread"):
        raise ValueError(f"parallel = {parallel!r}: choose 'serial' or 'thread'")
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
    times: dict = {}
    period, is_compiled = _period_function(loop, objective, compiled, times)
    data = scenario_data(loop, scenarios, plants, periods)
    one = _scenario_function(period, loop, periods)
    cost, cost_gradient, mapped = _cost_functions(one, data, parallel)
    halves = Halves(part_functions(one, data, DATA_NAMES, TERMS))
    times["build"] = _time.perf_counter() - began - times.get("compile", 0.0)
    # Symbolic Functions of the gains alone (tests, embedding in other expressions).
    g = ca.MX.sym("gains", len(GAIN_NAMES))
    results = mapped(g, *(ca.DM(data[name]) for name in DATA_NAMES))
    k = plants.shape[1]
    labels = tuple(f"headroom {sc.name} (plant {j})" for sc in scenarios for j in range(k))
    return TuningObjective(
        terms=ca.Function(
            "terms", [g], [results[0:TERMS, :] @ ca.DM(data["weights"])], ["gains"], ["terms"]
        ),
        excess=ca.Function("excess", [g], [results[TERMS, :].T], ["gains"], ["excess"]),
        labels=labels,
        closed_loop=loop,
        scenarios=scenarios,
        periods=periods,
        plants=plants,
        cost=cost,
        cost_gradient=cost_gradient,
        data=tuple(data[name] for name in (*DATA_NAMES, "weights")),
        compiled=is_compiled,
        build_times=times,
        halves=halves,
    )
