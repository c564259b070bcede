"""Derivative-free baseline of :func:`rotoropt.tune_pid` on the same objective and simulator.

:func:`tune_derivative_free` minimises the cost of a :func:`rotoropt.tuning._tune.tuning_problem`
with scipy's Nelder-Mead or differential evolution, calling the same compiled
simulation (:class:`rotoropt.tuning._function.SimulationFunction`, cost only, no gradient)
and the same ``Ms`` constraints: a point that violates them is charged
``J + 10 (1 + sum of violations)``, so any feasible point beats any infeasible one, and the
best *feasible* point seen is returned.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.optimize

from rotoropt.pid._gains import PidGains

__all__ = ["BaselineResult", "tune_derivative_free"]

_PENALTY = 10.0
_METHODS = ("nelder-mead", "differential-evolution")


@dataclass(frozen=True)
class BaselineResult:
    """Result of :func:`tune_derivative_free`."""

    method: str
    gains: PidGains
    """Best feasible gains seen (the initial ones if none improved)."""
    cost: float
    initial_cost: float
    evaluations: int
    """Simulations run (each flies every scenario once)."""
    wall_time: float
    """Seconds in the optimiser (the problem was built before)."""
    history: tuple[tuple[int, float, float], ...]
    """``(evaluation, best feasible cost so far, seconds)`` at every improvement."""
    feasible: bool = True
    """False when no evaluated point met the constraints (the initial gains are returned)."""

    def to_dict(self) -> dict:
        return {
            "method": self.method,
            "cost": self.cost,
            "initial_cost": self.initial_cost,
            "evaluations": self.evaluations,
            "feasible": self.feasible,
            "wall_time": self.wall_time,
            "history": [list(h) for h in self.history],
        }


class _Stop(Exception):
    pass


def tune_derivative_free(
    problem,
    initial: PidGains,
    *,
    method: str = "nelder-mead",
    max_evaluations: int = 400,
    seed: int = 0,
    progress: Callable[[int, float, float], None] | None = None,
) -> BaselineResult:
    """Minimise ``problem``'s cost without gradients, from the gains ``initial``.

    Parameters
    ----------
    problem : Problem
        The problem of :func:`rotoropt.tuning._tune.tuning_problem`.
    initial : PidGains
        Start (Nelder-Mead's first vertex; one member of the initial population of
        differential evolution); also fixes the loop rates of the result.
    method : {"nelder-mead", "differential-evolution"}
    max_evaluations : int
        Budget of simulations; the search stops when it is spent.
    seed : int
        Seed of differential evolution's population (Latin hypercube in the bounds).
    progress : callable, optional
        ``progress(evaluations, best_cost, seconds)`` at every improvement.
    """
    if method not in _METHODS:
        raise ValueError(f"method = {method!r}: choose one of {_METHODS}")
    if max_evaluations < 2:
        raise ValueError(f"max_evaluations = {max_evaluations!r}: need at least 2")
    began = time.perf_counter()
    theta0 = problem.theta_of(initial)
    charged = _Charged(problem, max_evaluations, progress, began)
    initial_cost = problem.simulation.values(theta0)[0]
    search = _nelder_mead if method == "nelder-mead" else _differential_evolution
    with contextlib.suppress(_Stop):  # the budget is spent
        search(charged, problem, theta0, max_evaluations, seed)
    found = charged.best_x is not None
    gains = initial
    if found:
        gains = PidGains.from_vector(
            problem.gains(charged.best_x),
            outer_rate=initial.outer_rate,
            inner_rate=initial.inner_rate,
        )
    return BaselineResult(
        method=method,
        gains=gains,
        cost=float(charged.best_f) if found else float(initial_cost),
        initial_cost=float(initial_cost),
        evaluations=charged.count,
        wall_time=time.perf_counter() - began,
        history=tuple(charged.history),
        feasible=found,
    )


class _Charged:
    """The searches' objective: the cost, plus ``10 (1 + sum of Ms violations)`` at an
    infeasible point; keeps the best feasible point and stops (``_Stop``) when the budget
    of simulations is spent."""

    def __init__(self, problem, budget: int, progress, began: float):
        self.problem, self.budget, self.progress, self.began = problem, budget, progress, began
        self.count = 0
        self.best_x: np.ndarray | None = None
        self.best_f = np.inf
        self.history: list[tuple[int, float, float]] = []

    def __call__(self, theta: np.ndarray) -> float:
        problem = self.problem
        if self.count >= self.budget:
            raise _Stop
        theta = np.clip(np.asarray(theta, float), problem.lower, problem.upper)
        self.count += 1
        cost = problem.simulation.values(theta)[0]
        violation = 0.0
        if problem.upper_g.size:
            ms = np.asarray(problem.constraint_ms(theta), float).ravel()
            violation += float(np.sum(np.maximum(ms - problem.upper_g, 0.0)))
        if violation <= 1e-9 and cost < self.best_f:
            self.best_x, self.best_f = theta.copy(), cost
            elapsed = time.perf_counter() - self.began
            self.history.append((self.count, cost, elapsed))
            if self.progress is not None:
                self.progress(self.count, cost, elapsed)
        if not np.isfinite(cost):
            return 1e3 * _PENALTY
        return cost if violation <= 1e-9 else cost + _PENALTY * (1.0 + violation)


def _nelder_mead(charged, problem, theta0: np.ndarray, budget: int, seed: int) -> None:
    # Initial simplex: +25 % on each gain (0.22 on a log-gain, 0.25 on a linearly scaled D
    # term, whose variable is 0 at the defaults), clipped to the bounds.
    lower, upper = problem.lower, problem.upper
    step = np.where(problem.log, np.log(1.25), 0.25)
    simplex = [theta0] + [
        np.clip(theta0 + step[k] * np.eye(theta0.size)[k], lower, upper) for k in range(theta0.size)
    ]
    scipy.optimize.minimize(
        charged,
        theta0,
        method="Nelder-Mead",
        bounds=list(zip(lower, upper, strict=True)),
        options={
            "maxfev": budget,
            "initial_simplex": np.array(simplex),
            "xatol": 1e-4,
            "fatol": 1e-6,
        },
    )


def _differential_evolution(charged, problem, theta0: np.ndarray, budget: int, seed: int) -> None:
    lower, upper = problem.lower, problem.upper
    popsize = 5  # members per variable: 5 n simulations per generation
    rng = np.random.default_rng(seed)
    population = lower + rng.random((popsize * theta0.size, theta0.size)) * (upper - lower)
    population[0] = theta0
    scipy.optimize.differential_evolution(
        charged,
        list(zip(lower, upper, strict=True)),
        init=population,
        maxiter=max(1, budget // (popsize * theta0.size)),
        seed=seed,
        polish=False,
        tol=0.0,
    )
