"""Gain tuning as a nonlinear program: bounds, named constraints, ipopt, progress, best feasible.

:func:`minimise` is the solver layer: it knows nothing about multicopters. It takes a
CasADi Function of the decision vector (the cost) and optionally a Function of the
same vector (constraints ``g <= upper``, each entry named), solves with ipopt and a
limited-memory Hessian, reports every iteration to a progress callback and returns the
best *feasible* point it saw. If no point met the constraints it returns the initial
guess and a message naming the constraint that could not be met and by how much.

:func:`rotoropt.tune_pid` (:mod:`rotoropt.tuning._tune`) builds the cost and
constraints of a vehicle's cascaded PID and calls :func:`minimise`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

__all__ = ["Progress", "Solution", "minimise"]


@dataclass(frozen=True)
class Progress:
    """One optimiser iteration, passed to the ``progress`` callback."""

    start: int
    """Index of the start (0 without multi-start)."""
    iteration: int
    """Iteration number of this start (0 is the initial point)."""
    cost: float
    """Objective value (dimensionless, as built by the caller)."""
    violation: float
    """Largest constraint violation ``max(g - upper, 0)`` in the constraints' own units."""
    elapsed: float
    """Seconds since :func:`minimise` began."""


@dataclass(frozen=True)
class Solution:
    """Result of :func:`minimise`."""

    x: np.ndarray
    """Best feasible decision vector (the initial guess if none was feasible)."""
    cost: float
    """Objective at :attr:`x`."""
    constraint: np.ndarray
    """Constraint values at :attr:`x` (same order as ``labels``)."""
    success: bool
    """True when ipopt converged and :attr:`x` is its (feasible) solution."""
    feasible: bool
    """True when :attr:`x` meets every constraint (within ``feasibility_tol``)."""
    message: str
    """What happened, naming any violated constraint with its value, bound and excess."""
    history: tuple[Progress, ...]
    """Every iteration of every start, in order."""
    iterations: int
    """Total ipopt iterations over all starts."""
    wall_time: float
    """Seconds spent in :func:`minimise`."""
    initial_cost: float
    """Objective at the initial guess."""
    labels: tuple[str, ...] = field(default=())
    converged: bool = False
    """True when ipopt reported convergence (``Solve_Succeeded`` or
    ``Solved_To_Acceptable_Level``) at a feasible point on some start."""
    status: str = ""
    """ipopt's ``return_status``: of the converged start (the best one) if any, else of the
    last start."""


class _Monitor(ca.Callback):
    """ipopt iteration callback: records iterates and forwards progress to the caller."""

    def __init__(self, nx: int, ng: int, sink: Callable[[np.ndarray, float, np.ndarray], None]):
        ca.Callback.__init__(self)
        self._nx, self._ng, self._sink = nx, ng, sink
        self.construct("tuning_monitor", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self._nx)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self._ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        self._sink(
            np.asarray(arg[0], dtype=float).ravel(),
            float(arg[1]),
            np.asarray(arg[2], dtype=float).ravel(),
        )
        return [0]


def _violation(g: np.ndarray, upper: np.ndarray) -> np.ndarray:
    return np.maximum(g - upper, 0.0) if g.size else np.zeros(0)


def _describe(g: np.ndarray, upper: np.ndarray, labels: tuple[str, ...]) -> str:
    excess = g - upper
    worst = np.argsort(-excess)[: min(3, int(np.sum(excess > 0)))]
    return "; ".join(
        f"{labels[k]} = {g[k]:.4g} > {upper[k]:.4g} (by {excess[k]:.3g})" for k in worst
    )


def _constraints(constraint, x, constraint_upper, labels) -> tuple:
    """``(g, g_upper, labels)``: the constraint expression at ``x`` (none: 0 rows), its
    upper bounds broadcast to its rows and a label per row."""
    g = constraint(x) if constraint is not None else ca.MX(0, 1)
    m = int(g.numel())
    g_upper = np.broadcast_to(np.asarray(constraint_upper, float), (m,)) if m else np.zeros(0)
    if m and len(labels) != m:
        labels = tuple(f"g[{k}]" for k in range(m))
    return g, g_upper, labels


def _starts(x0, lower, upper, multi_start: int, spread: float, seed) -> list[np.ndarray]:
    """``x0`` and ``multi_start - 1`` points around it (uniform, half-width ``spread``,
    clipped to the bounds) from ``numpy.random.default_rng(seed)``."""
    rng = np.random.default_rng(seed)
    return [x0] + [
        np.clip(x0 + rng.uniform(-spread, spread, x0.size), lower, upper)
        for _ in range(multi_start - 1)
    ]


def minimise(
    objective: ca.Function,
    x0,
    lower,
    upper,
    *,
    constraint: ca.Function | None = None,
    constraint_upper=None,
    labels: tuple[str, ...] = (),
    progress: Callable[[Progress], None] | None = None,
    max_iter: int = 60,
    tol: float = 1e-6,
    feasibility_tol: float = 1e-6,
    multi_start: int = 1,
    spread: float = 0.5,
    seed: int = 0,
    solver_options: dict | None = None,
) -> Solution:
    """Minimise ``objective(x)`` over ``lower <= x <= upper`` subject to ``constraint(x) <= bound``.

    Parameters
    ----------
    objective : casadi.Function
        ``x (n,) -> cost (1,)``; differentiable (CasADi AD gives the gradient).
    x0, lower, upper : (n,) array
        Initial guess and simple bounds.
    constraint : casadi.Function, optional
        ``x (n,) -> g (m,)``; the constraints are ``g <= constraint_upper``.
    constraint_upper : (m,) array
        Upper bounds of ``g``.
    labels : tuple of str
        A name per entry of ``g`` (with its unit), used in messages.
    progress : callable, optional
        Called with a :class:`Progress` at every iteration; must not block for long.
    max_iter, tol : ipopt's iteration limit and tolerance (per start).
    feasibility_tol : float
        A point is feasible when every ``g - upper <= feasibility_tol * max(1, |upper|)``.
    multi_start : int
        Number of starts: the first at ``x0``, the others at ``x0`` plus uniform noise of
        half-width ``spread`` (clipped to the bounds), from ``numpy.random.default_rng(seed)``.
    solver_options : dict, optional
        Extra ipopt options (``"ipopt.<name>"`` keys) merged over the defaults.

    Returns
    -------
    Solution
        The best feasible point seen over all iterations of all starts.
    """
    began = time.perf_counter()
    x0, lower, upper = _checked_start(x0, lower, upper, multi_start)
    n = x0.size
    x = ca.MX.sym("x", n)
    g, g_upper, labels = _constraints(constraint, x, constraint_upper, labels)
    m = int(g.numel())
    cost_fun = ca.Function("cost", [x], [objective(x), g])
    record = _Recorder(g_upper, feasibility_tol * np.maximum(1.0, np.abs(g_upper)), progress, began)
    f0, g0 = (np.asarray(v, float).ravel() for v in cost_fun(x0))
    initial_cost = float(f0[0])
    if not np.isfinite(initial_cost):
        raise ValueError(f"the objective at the initial guess is {initial_cost}; check the inputs")
    options = _ipopt_options(max_iter, tol, _Monitor(n, m, record), solver_options)
    solver = ca.nlpsol("tune", "ipopt", {"x": x, "f": objective(x), "g": g}, options)
    starts = _starts(x0, lower, upper, multi_start, spread, seed)
    bounds = {"lbx": lower, "ubx": upper, "ubg": g_upper, "lbg": -np.inf}
    converged, iterations, status, x_last = _run_starts(solver, starts, bounds, cost_fun, record)
    if converged:
        status = min(converged, key=lambda c: c[0])[2]
    # ipopt relaxes the bounds by bound_relax_factor (1e-8): a gain bounded at 0 may come back
    # as -4e-10, which PidGains rightly refuses. Clip to the bounds the problem states.
    x_best = np.clip(record.best_x if record.best_x is not None else x0, lower, upper)
    fb, gb = (np.asarray(v, float).ravel() for v in cost_fun(x_best))
    feasible = record.feasible(gb)
    message = _message(
        record, feasible, bool(converged), status, initial_cost, float(fb[0]),
        (g0, g_upper, labels), lambda: np.asarray(cost_fun(x_last)[1], float).ravel(),
    )  # fmt: skip
    return Solution(
        x=np.asarray(x_best, float).copy(),
        cost=float(fb[0]),
        constraint=gb,
        success=bool(converged) and feasible,
        feasible=feasible,
        message=message,
        history=tuple(record.history),
        iterations=iterations,
        wall_time=time.perf_counter() - began,
        initial_cost=initial_cost,
        labels=tuple(labels),
        converged=bool(converged),
        status=status,
    )


def _ipopt_options(max_iter: int, tol: float, monitor, extra: dict | None) -> dict:
    """Quiet ipopt with a limited-memory Hessian and the iteration callback, ``extra`` over."""
    options = {
        "ipopt.print_level": 0,
        "print_time": False,
        "ipopt.sb": "yes",
        "ipopt.max_iter": max_iter,
        "ipopt.tol": tol,
        "ipopt.acceptable_tol": 10 * tol,
        "ipopt.hessian_approximation": "limited-memory",
        "iteration_callback": monitor,
        "iteration_callback_ignore_errors": False,
    }
    options.update(extra or {})
    return options


def _run_starts(solver, starts, bounds: dict, cost_fun, record) -> tuple:
    """ipopt from every start: ``(converged, iterations, status, last x)``, ``converged``
    the ``(cost, x, status)`` of every start that converged at a feasible point."""
    converged, iterations, status, x_last = [], 0, "", starts[0]
    for k, start in enumerate(starts):
        record.start, record.iteration = k, 0
        out = solver(x0=start, **bounds)
        stats = solver.stats()
        iterations += int(stats.get("iter_count", 0))
        status = str(stats.get("return_status", ""))
        x_last = np.asarray(out["x"], float).ravel()
        fk, gk = (np.asarray(v, float).ravel() for v in cost_fun(x_last))
        if stats.get("success", False) and record.feasible(gk):
            converged.append((float(fk[0]), x_last, status))
        # The returned point counts like any iterate (ipopt may stop between callbacks).
        record.start = k
        record(x_last, float(fk[0]), gk)
    return converged, iterations, status, x_last


def _checked_start(x0, lower, upper, multi_start: int) -> tuple:
    """``(x0, lower, upper)`` as flat float arrays, refused with a clear error when the
    bounds do not fit ``x0`` or are crossed, or ``multi_start < 1``."""
    x0 = np.asarray(x0, dtype=float).ravel()
    lower = np.asarray(lower, dtype=float).ravel()
    upper = np.asarray(upper, dtype=float).ravel()
    n = x0.size
    if lower.shape != (n,) or upper.shape != (n,) or np.any(lower > upper):
        raise ValueError(f"bounds must be ({n},) with lower <= upper, got {lower} and {upper}")
    if multi_start < 1:
        raise ValueError(f"multi_start = {multi_start!r}: must be at least 1")
    return x0, lower, upper


class _Recorder:
    """Every iterate: its :class:`Progress` in :attr:`history`, forwarded to ``progress``,
    and the best feasible one (:attr:`best_x`, :attr:`best_f`)."""

    def __init__(self, g_upper: np.ndarray, scale: np.ndarray, progress, began: float):
        self.g_upper, self.scale, self.progress, self.began = g_upper, scale, progress, began
        self.history: list[Progress] = []
        self.best_x: np.ndarray | None = None
        self.best_f = np.inf
        self.start = 0
        self.iteration = 0

    def feasible(self, g: np.ndarray) -> bool:
        return bool(np.all(_violation(g, self.g_upper) <= self.scale))

    def __call__(self, xk: np.ndarray, fk: float, gk: np.ndarray) -> None:
        violation = _violation(gk, self.g_upper)
        item = Progress(
            self.start,
            self.iteration,
            fk,
            float(violation.max()) if violation.size else 0.0,
            time.perf_counter() - self.began,
        )
        self.iteration += 1
        self.history.append(item)
        if np.isfinite(fk) and np.all(violation <= self.scale) and fk < self.best_f:
            self.best_x, self.best_f = xk.copy(), fk
        if self.progress is not None:
            self.progress(item)


def _message(record, feasible, converged, status, initial_cost, cost, at_start, last_g) -> str:
    """What happened, in words: converged, stopped early (naming the constraint the last
    iterate violates, ``last_g()``), or no feasible point (naming the constraints violated at
    the start, ``at_start = (g0, upper, labels)``)."""
    g0, g_upper, labels = at_start
    if record.best_x is None:
        if record.feasible(g0):
            return "no iterate improved on the initial gains; returning them"
        least = min(record.history, key=lambda h: h.violation)
        return (
            "no feasible gains found: the constraints could not be met "
            f"(least violation {least.violation:.3g} at start {least.start}, "
            f"iteration {least.iteration}); at the initial gains: "
            f"{_describe(g0, g_upper, labels)}. Returning the initial gains."
        )
    if not feasible:
        return f"the best iterate violates {_describe(last_g(), g_upper, labels)}"
    if converged:
        return f"converged ({status}); cost {initial_cost:.6g} -> {cost:.6g}"
    excess = ""
    if record.history[-1].violation > 0:
        excess = "; the last iterate violates " + _describe(last_g(), g_upper, labels)
    return (
        f"ipopt stopped without converging ({status}){excess}. Returning the best "
        f"feasible gains seen: cost {initial_cost:.6g} -> {cost:.6g}"
    )
