"""``tune_pid``: the cascaded PID's gains by gradient-based optimisation on the closed loop.

Decision variables are groups of gains (one group per loop and term; with
``symmetric=True`` roll = pitch and north = east share a group), scaled by their
default values so that every variable is about 1. The cost is

.. math:: J = \\sum_s w_s \\,\\mathrm{ITAE}_s + w_e\\,\\mathrm{effort} + w_d\\,\\mathrm{smoothness}

over the scenarios of :mod:`rotoropt.tuning._scenarios` (averaged over plants when
robust), subject to the rotor-speed headroom and tilt soft-max constraints of every
scenario and plant and to ``|S_ii(j w)| <= Ms_max`` for every actuator channel ``i`` broken
at the plant input with all other loops closed, on a frequency grid
(:mod:`rotoropt.pid._margins_input`). ipopt solves it with CasADi's exact gradients.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from rotoropt.model._model import Model
from rotoropt.pid._gains import PidGains, default_gains
from rotoropt.pid._gains_file import save_gains
from rotoropt.pid._margins import LoopMargins, loop_margins
from rotoropt.pid._margins_input import InputMargins, input_margins
from rotoropt.sim._setup import resolve_model
from rotoropt.tuning._nlp import Progress, minimise
from rotoropt.tuning._objective import Scenario
from rotoropt.tuning._problem import decision_groups, tuning_problem
from rotoropt.vehicle._parts import Vehicle

__all__ = ["TuningResult", "decision_groups", "tune_pid", "tuning_problem"]
# decision_groups and tuning_problem live in _tuning_problem (re-exported).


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
        }


def _check_arguments(objective, ms_max, duration, dt, max_iter, multi_start, bound_factor):
    """Refuse bad settings before the (tens of seconds of) compiling starts."""
    from rotoropt._util.checks import choice, positive, whole

    choice(objective, "objective", ("itae", "ise"))
    if ms_max is not None and not (positive(ms_max, "ms_max") > 1):
        raise ValueError(f"ms_max = {ms_max!r}: the sensitivity peak is at least 1; use > 1")
    positive(duration, "duration", unit="s")
    positive(dt, "dt", unit="s")
    if dt >= duration:
        raise ValueError(f"dt = {dt!r} s: must be shorter than the duration {duration!r} s")
    whole(max_iter, "max_iter")
    whole(multi_start, "multi_start")
    if not positive(bound_factor, "bound_factor") > 1:
        raise ValueError(f"bound_factor = {bound_factor!r}: must be > 1 (gains move in [g/f, g f])")


def tune_pid(
    vehicle: Vehicle | Model | str | Path,
    *,
    objective: str = "itae",
    ms_max: float | None = 1.7,
    robust: bool = False,
    symmetric: bool = True,
    filters: bool = False,
    initial: PidGains | None = None,
    scenarios: tuple[Scenario, ...] | None = None,
    duration: float = 5.0,
    dt: float = 2e-3,
    motors: bool = True,
    effort_weight: float = 1.0,
    smoothness_weight: float = 0.05,
    bound_factor: float = 5.0,
    ms_points: int = 200,
    max_iter: int = 40,
    multi_start: int = 1,
    seed: int = 0,
    compile: bool = True,
    solver_options: dict | None = None,
    progress: Callable[[Progress], None] | None = None,
) -> TuningResult:
    """Tune the cascaded PID of ``vehicle`` on its nonlinear closed loop.

    Parameters
    ----------
    vehicle : Vehicle, Model, preset name or path
    objective : {"itae", "ise"}
        Time-weighted absolute or squared tracking error.
    ms_max : float or None
        Bound on the peak sensitivity ``max |S_ii|`` of every actuator channel broken at the
        plant input with the whole cascade closed, at the hover linearisation; None: no bound.
    robust : bool
        Fly every scenario on the nominal plant and on mass and inertia +-20 % and kT -10 %
        (the controller keeps the nominal model) and average the cost over them.
    symmetric : bool
        roll = pitch and north = east gains.
    filters : bool
        Also tune the derivative filter time constants.
    initial : PidGains, optional
        Initial guess (and rates); :func:`rotoropt.default_gains` by default.
    scenarios : tuple of Scenario, optional
        :func:`rotoropt.tuning._scenarios.default_scenarios` by default: steps north, east
        and up, a yaw step, a gust, a 1 m circle at 0.2 Hz without drag, the same circle on
        a plant 20 % heavier, hover in a steady 2.8 m/s wind (docs/tuning.md).
    duration, dt : float, s
        Scenario length and physics step (RK4, 500 Hz by default).
    motors : bool
        Motor dynamics in the plant.
    effort_weight, smoothness_weight : float
        Weights of the control-effort and smoothness terms.
    bound_factor : float
        Each gain may move within ``[default / f, default * f]`` (and its layout bounds).
    max_iter, multi_start, seed
        ipopt iterations per start, number of starts, seed of the extra starts.
    compile : bool
        Compile the scenario cost and its reverse-mode gradient to C once
        (:func:`rotoropt._util.codegen.compile_function`, ~20 s, cached on disk by the code's
        hash, so later runs only load them); otherwise the CasADi virtual machines run them.
    solver_options : dict, optional
        Extra ipopt options (``"ipopt.<name>"`` keys) over those of :func:`minimise`.
    progress : callable, optional
        Receives a :class:`Progress` per iteration (the library never prints).

    Returns
    -------
    TuningResult
        If the constraints cannot be met, ``success`` is False, ``gains`` are the best feasible
        gains seen (or the initial ones) and ``message`` names the constraint and the excess.
    """
    began = time.perf_counter()
    _check_arguments(objective, ms_max, duration, dt, max_iter, multi_start, bound_factor)
    model = resolve_model(vehicle)
    initial = default_gains(model, dt=dt) if initial is None else initial
    problem = tuning_problem(
        model,
        initial,
        objective=objective,
        ms_max=ms_max,
        robust=robust,
        symmetric=symmetric,
        filters=filters,
        scenarios=scenarios,
        duration=duration,
        dt=dt,
        motors=motors,
        effort_weight=effort_weight,
        smoothness_weight=smoothness_weight,
        bound_factor=bound_factor,
        ms_points=ms_points,
        compile=compile,
    )
    theta0 = problem.theta_of(initial)
    # Gains that already exceed the headroom/tilt limits (a high thrust-to-weight vehicle
    # overshooting max_tilt in a step, say) get the defaults' own excess as the bound:
    # the tuned gains may not be worse than the defaults, and the message says so.
    upper_g, note = problem.upper_g.copy(), ""
    excess0 = problem.simulation.values(theta0)[1]
    if excess0 > 0:
        upper_g[0] = excess0
        note = (
            f" (the initial gains exceed the headroom/tilt limits by {excess0:.3g}; that "
            "excess was the bound)"
        )
    options = {"ipopt.limited_memory_max_history": 30}
    options.update(solver_options or {})
    solution = minimise(
        problem.cost,
        theta0,
        problem.lower,
        problem.upper,
        constraint=problem.constraint,
        constraint_upper=upper_g,
        labels=problem.labels,
        progress=progress,
        max_iter=max_iter,
        multi_start=multi_start,
        seed=seed,
        solver_options=options,
    )
    tuned = PidGains.from_vector(
        problem.gains(solution.x), outer_rate=initial.outer_rate, inner_rate=initial.inner_rate
    )
    with warnings.catch_warnings():
        # Polynomial arithmetic of python-control on tiny inertias warns about conditioning;
        # the margins are cross-checked against the CasADi route in the tests.
        warnings.simplefilter("ignore")
        margins = loop_margins(problem.channels, problem.system, tuned.vector())
        before = loop_margins(problem.channels, problem.system, initial.vector())
    at_input, disk = input_margins(problem.channels, problem.system, tuned.vector())
    at_input0, disk0 = input_margins(problem.channels, problem.system, initial.vector())
    return TuningResult(
        gains=tuned,
        initial_gains=initial,
        cost=solution.cost,
        initial_cost=solution.initial_cost,
        success=solution.success,
        converged=solution.converged,
        status=solution.status,
        feasible=solution.feasible,
        message=solution.message + note,
        history=solution.history,
        margins=margins,
        initial_margins=before,
        input_margins=at_input,
        initial_input_margins=at_input0,
        disk_margin=disk,
        initial_disk_margin=disk0,
        wall_time=time.perf_counter() - began,
        solve_time=solution.wall_time,
        iterations=solution.iterations,
        decision_names=tuple("=".join(g) for g in problem.groups),
        options={
            "vehicle": model.vehicle.name,
            "objective": objective,
            "ms_max": ms_max,
            "robust": robust,
            "symmetric": symmetric,
            "filters": filters,
            "duration": duration,
            "dt": dt,
            "motors": motors,
            "effort_weight": effort_weight,
            "smoothness_weight": smoothness_weight,
        },
    )
