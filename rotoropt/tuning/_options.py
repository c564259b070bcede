"""``TuningOptions``: the settings of :func:`rotoropt.tune_pid` that travel together.

One frozen dataclass, checked when it is made (before any compiling), used by
:func:`rotoropt.tune_pid`, :func:`rotoropt.tuning._problem.tuning_problem`, the CLI command
``rotoropt tune`` and the tuning study, instead of the same keyword arguments declared in
each of them.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace

from rotoropt._util.checks import choice, positive, whole

__all__ = ["TuningOptions"]


@dataclass(frozen=True)
class TuningOptions:
    """Settings of :func:`rotoropt.tune_pid` (docs/tuning.md).

    Raises
    ------
    ValueError
        On a bad value, naming the option and the value.
    """

    objective: str = "itae"
    """``"itae"`` or ``"ise"``: time-weighted absolute or squared tracking error."""
    ms_max: float | None = 1.7
    """Bound on ``max |S_ii|`` of every actuator channel broken at the plant input with the
    whole cascade closed (hover linearisation); None: no bound."""
    robust: bool = False
    """Fly every scenario on the nominal plant and on mass and inertia +-20 %, kT -10 %."""
    symmetric: bool = True
    """roll = pitch and north = east share a decision variable."""
    filters: bool = False
    """Also tune the derivative filter time constants."""
    scenarios: tuple | None = None
    """Scenarios of the objective; :func:`rotoropt.tuning._scenarios.default_scenarios`."""
    duration: float = 3.0
    """s, length of every scenario."""
    dt: float = 2e-3
    """s, physics step (500 Hz, the inner loop's rate)."""
    motors: bool = True
    """Motor dynamics in the plant."""
    effort_weight: float = 1.0
    smoothness_weight: float = 0.05
    saturation_weight: float = 1.0
    """Weight of the smooth rotor-headroom / tilt excess term of the cost."""
    bound_factor: float = 5.0
    """Each gain moves within ``[default / f, default f]`` (and its layout bounds)."""
    ms_points: int = 200
    """Frequencies per channel of the Ms constraint grid."""
    max_iter: int = 100
    """ipopt iterations per start."""
    tol: float = 1e-3
    """ipopt's ``tol`` for ``Solve_Succeeded``: its NLP error, the largest of the dual
    infeasibility (here the largest derivative of the Lagrangian with respect to a
    decision variable, mostly log-gains), the constraint violation and the
    complementarity."""
    acceptable_tol: float = 3e-2
    """ipopt's ``Solved_To_Acceptable_Level``: the NLP error at most this, the constraint
    violation at most ``1e-4`` (Ms units) and the cost changing by less than
    ``acceptable_obj_change_tol`` (relative) per iteration, for ``acceptable_iter``
    consecutive iterations. The closed loop's clips (allocation, tilt, integrator limits)
    leave kinks in the cost, so its gradient does not fall much below 1e-2 near the optimum
    (docs/tuning.md, "Convergence")."""
    acceptable_obj_change_tol: float = 1e-3
    acceptable_iter: int = 3
    multi_start: int = 1
    seed: int = 0
    compiled: bool = True
    """Compile the scenario cost and its gradient to C (cached on disk); ``compiled=`` as
    everywhere in rotoropt (``compile=`` is its deprecated former name)."""
    solver_options: Mapping | None = None
    """Extra ipopt options (``"ipopt.<name>"`` keys) over the tuner's."""

    def __post_init__(self) -> None:
        choice(self.objective, "objective", ("itae", "ise"))
        if self.ms_max is not None and not (positive(self.ms_max, "ms_max") > 1):
            raise ValueError(
                f"ms_max = {self.ms_max!r}: the sensitivity peak is at least 1; use > 1"
            )
        for name in ("robust", "symmetric", "filters", "motors", "compiled"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} = {getattr(self, name)!r}: must be True or False")
        positive(self.duration, "duration", unit="s")
        positive(self.dt, "dt", unit="s")
        if self.dt >= self.duration:
            raise ValueError(
                f"dt = {self.dt!r} s: must be shorter than the duration {self.duration!r} s"
            )
        for name in ("effort_weight", "smoothness_weight", "saturation_weight"):
            value = getattr(self, name)
            if isinstance(value, bool) or not (
                isinstance(value, int | float) and math.isfinite(value) and value >= 0
            ):
                raise ValueError(f"{name} = {value!r}: must be a finite number >= 0")
        if not positive(self.bound_factor, "bound_factor") > 1:
            raise ValueError(
                f"bound_factor = {self.bound_factor!r}: must be > 1 (gains move in [g/f, g f])"
            )
        whole(self.ms_points, "ms_points", minimum=2)
        whole(self.max_iter, "max_iter")
        whole(self.multi_start, "multi_start")
        whole(self.seed, "seed", minimum=0)
        positive(self.tol, "tol")
        positive(self.acceptable_tol, "acceptable_tol")
        positive(self.acceptable_obj_change_tol, "acceptable_obj_change_tol")
        whole(self.acceptable_iter, "acceptable_iter")
        if self.scenarios is not None:
            from rotoropt.tuning._scenarios import Scenario

            scenarios = tuple(self.scenarios)
            if not scenarios or not all(isinstance(s, Scenario) for s in scenarios):
                raise ValueError(
                    f"scenarios = {self.scenarios!r}: give a non-empty sequence of Scenario"
                )
            object.__setattr__(self, "scenarios", scenarios)
        if self.solver_options is not None and not isinstance(self.solver_options, Mapping):
            raise ValueError(
                f"solver_options = {self.solver_options!r}: must be a mapping of ipopt options"
            )

    @property
    def term_weights(self) -> tuple[float, float, float, float]:
        """Weights of tracking, effort, smoothness and saturation in the cost."""
        return (1.0, self.effort_weight, self.smoothness_weight, self.saturation_weight)

    @property
    def ipopt_options(self) -> dict:
        """The convergence settings as ipopt options (``"ipopt.<name>"`` keys).

        A monotone barrier from ``mu = 1e-4``: with a few hundred Ms constraints (4 channels
        x ``ms_points``) the barrier term ``mu sum log(slack)`` at ipopt's adaptive ``mu``
        (from 0.1) is as large as the cost itself, and its changes dominated the steps (the
        cost rose by 30 % over several iterations, then fell back); the start is strictly
        feasible (the defaults meet the Ms bound), so a small barrier is safe. Measured on
        the Crazyflie: 20 iterations to ``Solved_To_Acceptable_Level`` against 59
        (docs/tuning.md, "Convergence")."""
        return {
            "ipopt.mu_strategy": "monotone",
            "ipopt.mu_init": 1e-4,
            "ipopt.acceptable_tol": self.acceptable_tol,
            "ipopt.acceptable_obj_change_tol": self.acceptable_obj_change_tol,
            "ipopt.acceptable_iter": self.acceptable_iter,
            "ipopt.acceptable_constr_viol_tol": 1e-4,
        }

    def with_overrides(self, **overrides) -> TuningOptions:
        """A copy with ``overrides`` (unknown names are refused by name)."""
        if "compile" in overrides:
            warnings.warn(
                "the tuning option compile= is deprecated; use compiled=",
                DeprecationWarning,
                stacklevel=3,
            )
            overrides["compiled"] = overrides.pop("compile")
        known = {f.name for f in fields(self)}
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise TypeError(
                f"unknown tuning option(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}"
            )
        return replace(self, **overrides) if overrides else self

    def to_dict(self) -> dict:
        """JSON-ready settings (scenarios by name)."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["scenarios"] = None if self.scenarios is None else [s.name for s in self.scenarios]
        out["solver_options"] = dict(self.solver_options or {})
        return out
