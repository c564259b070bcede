"""``tune_pid``: the cascaded PID's gains by gradient-based optimisation on the closed loop.

Decision variables are groups of gains (one group per loop and term; with
``symmetric=True`` roll = pitch and north = east share a group), as log-gains over their
default values (the D terms, 0 by default, linearly scaled). The cost is

.. math:: J = \\sum_s w_s \\,\\mathrm{ITAE}_s + w_e\\,\\mathrm{effort} + w_d\\,\\mathrm{smoothness}
   + w_s\\,\\mathrm{saturation}

over the scenarios of :mod:`rotoropt.tuning._scenarios` (averaged over plants when
robust), the saturation term a smooth penalty of the rotor-headroom and tilt excesses,
subject to ``|S_ii(j w)| <= Ms_max`` for every actuator channel ``i`` broken at the plant
input with all other loops closed, on a frequency grid (:mod:`rotoropt.pid._margins_input`).
ipopt solves it with CasADi's exact gradients. The settings are one
:class:`TuningOptions`.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rotoropt.model._model import Model
from rotoropt.pid._gains import PidGains, default_gains
from rotoropt.pid._gains_file import save_gains
from rotoropt.pid._margins import LoopMargins, loop_margins
from rotoropt.pid._margins_input import InputMargins, input_margins
from rotoropt.sim._setup import resolve_model
from rotoropt.tuning._nlp import Progress, Solution, minimise
from rotoropt.tuning._options import TuningOptions
from rotoropt.tuning._problem import decision_groups, tuning_problem
from rotoropt.vehicle._parts import Vehicle

__all__ = ["TuningOptions", "TuningResult", "decision_groups", "tune_pid", "tuning_problem"]
# decision_groups and tuning_problem live in _tuning_problem, TuningOptions in
# tuning/_options (re-exported).

TERM_NAMES = ("tracking", "effort", "smoothness", "saturation")


@dataclass(frozen=True)
class TuningResult:
    """Result of :func:`tune_pid`."""

    gains: PidGains
    """Tuned gains (the initial ones if no feasible improvement was found)."""
    initial_gains: PidGains
    cost: float
    initial_cost: float
    success: bool
    """ipopt converged and every constraint holds."""
    converged: bool
    """ipopt reported convergence (``Solve_Succeeded`` or ``Solved_To_Acceptable_Level``,
    tolerances ``tol`` and ``10 tol`` of :func:`rotoropt.tuning._nlp.minimise`) at a feasible
    point. When False the gains are the best feasible iterate seen, and :attr:`message` says
    so."""
    status: str
    """ipopt's return status (e.g. ``Maximum_Iterations_Exceeded``)."""
    feasible: bool
    message: str
    """What happened; names any violated constraint and by how much."""
    history: tuple[Progress, ...]
    """Iteration, cost and constraint violation of every iteration."""
    margins: dict[str, LoopMargins]
    """Per-loop margins (python-control), each loop with its inner loops closed and its
    outer loops open, with the tuned gains: extra information; ``ms_max`` bounds
    :attr:`input_margins`."""
    initial_margins: dict[str, LoopMargins]
    input_margins: dict[str, InputMargins]
    """Loop-at-a-time margins at the plant input (collective, roll, pitch, yaw), the whole
    cascade closed, with the tuned gains: the numbers ``ms_max`` bounds."""
    initial_input_margins: dict[str, InputMargins]
    disk_margin: float
    """MIMO balanced disk margin at the plant input (all four channels at once), tuned."""
    initial_disk_margin: float
    wall_time: float
    """Seconds for the whole call (building, compiling, solving, margins)."""
    solve_time: float
    """Seconds in the optimiser."""
    iterations: int
    decision_names: tuple[str, ...]
    """One label per decision variable (the tied gains joined by ``=``)."""
    options: dict = field(default_factory=dict)
    """The :class:`TuningOptions` used (JSON-ready) and the vehicle's name."""
    terms: dict = field(default_factory=dict)
    """Cost terms at the tuned gains: ``tracking``, ``effort``, ``smoothness``,
    ``saturation`` (unweighted)."""
    initial_terms: dict = field(default_factory=dict)
    headroom: float = 0.0
    """Soft maximum of the rotor-headroom / tilt excesses over all scenarios, tuned (<= 0:
    no rotor command within 2 % of its limit and the tilt within ``max_tilt``); reported,
    the cost's saturation term penalises it."""
    initial_headroom: float = 0.0

    def save(self, path: str | Path) -> Path:
        """Write the tuned gains as the TOML file ``rotoropt fly --gains`` reads."""
        return save_gains(self.gains, path)

    def to_dict(self) -> dict:
        """JSON-ready summary (gains by name, costs, margins, timing, history)."""
        return {
            "success": self.success,
            "converged": self.converged,
            "status": self.status,
            "feasible": self.feasible,
            "message": self.message,
            "cost": self.cost,
            "initial_cost": self.initial_cost,
            "gains": {
                name: self.gains[name] for group in self.decision_names for name in group.split("=")
            },
            "initial_gains": {
                name: self.initial_gains[name]
                for group in self.decision_names
                for name in group.split("=")
            },
            "input_margins": {k: v.to_dict() for k, v in self.input_margins.items()},
            "initial_input_margins": {
                k: v.to_dict() for k, v in self.initial_input_margins.items()
            },
            "disk_margin": self.disk_margin,
            "initial_disk_margin": self.initial_disk_margin,
            "margins": {k: v.to_dict() for k, v in self.margins.items()},
            "initial_margins": {k: v.to_dict() for k, v in self.initial_margins.items()},
            "wall_time": self.wall_time,
            "solve_time": self.solve_time,
            "iterations": self.iterations,
            "history": [[h.iteration, h.cost, h.violation, h.elapsed] for h in self.history],
            "options": self.options,
            "terms": self.terms,
            "initial_terms": self.initial_terms,
            "headroom": self.headroom,
            "initial_headroom": self.initial_headroom,
        }


def tune_pid(
    vehicle: Vehicle | Model | str | Path,
    options: TuningOptions | None = None,
    *,
    initial: PidGains | None = None,
    progress: Callable[[Progress], None] | None = None,
    **overrides,
) -> TuningResult:
    """Tune the cascaded PID of ``vehicle`` on its nonlinear closed loop.

    Parameters
    ----------
    vehicle : Vehicle, Model, preset name or path
    options : TuningOptions, optional
        The settings (:class:`TuningOptions`: objective, ``ms_max``, ``robust``,
        ``symmetric``, ``filters``, ``scenarios``, ``duration``, ``dt``, ``motors``, the term
        weights, ``bound_factor``, ``ms_points``, ``max_iter``, ``tol``, ``multi_start``,
        ``seed``, ``compiled``, ``solver_options``); its defaults if None.
    initial : PidGains, optional
        Initial guess (and rates); :func:`rotoropt.default_gains` at ``dt`` by default.
    progress : callable, optional
        Receives a :class:`Progress` per iteration (the library never prints).
    **overrides
        Any field of :class:`TuningOptions` by name, over ``options`` (``tune_pid(v,
        max_iter=20)``); an unknown name raises TypeError, a bad value ValueError, before
        any work starts.

    Returns
    -------
    TuningResult
        ``converged`` and ``status`` say whether ipopt converged; if the Ms constraints
        cannot be met, ``success`` is False, ``gains`` are the best feasible gains seen (or
        the initial ones) and ``message`` names the constraint and the excess.
    """
    began = time.perf_counter()
    options = (options or TuningOptions()).with_overrides(**overrides)
    model = resolve_model(vehicle)
    initial = default_gains(model, dt=options.dt) if initial is None else initial
    problem = tuning_problem(model, initial, options)
    try:
        return _result(problem, model, initial, options, progress, began)
    finally:
        problem.simulation.objective.close()  # the process flying half of the scenarios


def _result(problem, model, initial, options, progress, began) -> TuningResult:
    solution = _solve(problem, problem.theta_of(initial), options, progress)
    tuned = PidGains.from_vector(
        problem.gains(solution.x), outer_rate=initial.outer_rate, inner_rate=initial.inner_rate
    )
    return TuningResult(
        gains=tuned,
        initial_gains=initial,
        cost=solution.cost,
        initial_cost=solution.initial_cost,
        success=solution.success,
        converged=solution.converged,
        status=solution.status,
        feasible=solution.feasible,
        message=solution.message,
        history=solution.history,
        **_margins(problem, initial, tuned),
        wall_time=time.perf_counter() - began,
        solve_time=solution.wall_time,
        iterations=solution.iterations,
        decision_names=tuple("=".join(g) for g in problem.groups),
        options={"vehicle": model.vehicle.name, **options.to_dict()},
        **_terms(problem, solution.x, problem.theta_of(initial)),
    )


def _solve(problem, theta0: np.ndarray, options: TuningOptions, progress) -> Solution:
    """ipopt on the problem from ``theta0``, with the convergence settings of ``options``."""
    solver = {"ipopt.limited_memory_max_history": 30, **options.ipopt_options}
    solver.update(options.solver_options or {})
    return minimise(
        problem.cost,
        theta0,
        problem.lower,
        problem.upper,
        constraint=problem.constraint,
        constraint_upper=problem.upper_g,
        labels=problem.labels,
        progress=progress,
        max_iter=options.max_iter,
        tol=options.tol,
        multi_start=options.multi_start,
        seed=options.seed,
        solver_options=solver,
    )


def _margins(problem, initial: PidGains, tuned: PidGains) -> dict:
    """Per-loop margins (python-control) and the margins at the plant input, before and
    after: the :class:`TuningResult` fields by name."""
    with warnings.catch_warnings():
        # Polynomial arithmetic of python-control on tiny inertias warns about conditioning;
        # the margins are cross-checked against the CasADi route in the tests.
        warnings.simplefilter("ignore")
        margins = loop_margins(problem.channels, problem.system, tuned.vector())
        before = loop_margins(problem.channels, problem.system, initial.vector())
    at_input, disk = input_margins(problem.channels, problem.system, tuned.vector())
    at_input0, disk0 = input_margins(problem.channels, problem.system, initial.vector())
    return {
        "margins": margins,
        "initial_margins": before,
        "input_margins": at_input,
        "initial_input_margins": at_input0,
        "disk_margin": disk,
        "initial_disk_margin": disk0,
    }


def _terms(problem, theta: np.ndarray, theta0: np.ndarray) -> dict:
    """The cost terms and the headroom soft maximum at the tuned and the initial point."""
    _, headroom, terms = problem.simulation.values(np.clip(theta, problem.lower, problem.upper))
    _, headroom0, terms0 = problem.simulation.values(theta0)
    return {
        "terms": dict(zip(TERM_NAMES, map(float, terms), strict=True)),
        "initial_terms": dict(zip(TERM_NAMES, map(float, terms0), strict=True)),
        "headroom": float(headroom),
        "initial_headroom": float(headroom0),
    }
