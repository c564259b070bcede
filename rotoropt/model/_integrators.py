"""Fixed-step explicit Runge-Kutta steps (from Butcher tableaus) and CasADi's cvodes.

A step is a CasADi Function, so it can be iterated with ``mapaccum``, embedded
in optimisation problems (multiple shooting, MPC, tuning) and differentiated.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

__all__ = [
    "EULER",
    "HEUN",
    "INTEGRATORS",
    "RK3",
    "RK4",
    "ButcherTableau",
    "as_tableau",
    "cvodes_step",
    "explicit_rk_step",
]


@dataclass(frozen=True)
class ButcherTableau:
    """An explicit Runge-Kutta method: ``c``, strictly lower-triangular ``a``, weights ``b``."""

    name: str
    a: tuple[tuple[float, ...], ...]
    b: tuple[float, ...]
    c: tuple[float, ...]
    order: int

    def __post_init__(self) -> None:
        s = len(self.b)
        if len(self.c) != s or len(self.a) != s or any(len(row) != s for row in self.a):
            raise ValueError(f"{self.name}: a must be {s} x {s}, c of length {s}")
        a = np.array(self.a)
        if np.any(np.triu(a) != 0):
            raise ValueError(f"{self.name}: a must be strictly lower triangular (explicit)")
        if not np.isclose(sum(self.b), 1.0, rtol=0, atol=1e-14):
            raise ValueError(f"{self.name}: weights b sum to {sum(self.b)}, not 1")
        if not np.allclose(a.sum(axis=1), self.c, rtol=0, atol=1e-14):
            raise ValueError(f"{self.name}: row sums of a {a.sum(axis=1)} differ from c {self.c}")


EULER = ButcherTableau("euler", ((0.0,),), (1.0,), (0.0,), 1)
HEUN = ButcherTableau("heun", ((0.0, 0.0), (1.0, 0.0)), (0.5, 0.5), (0.0, 1.0), 2)
RK3 = ButcherTableau(
    "rk3",
    ((0.0, 0.0, 0.0), (0.5, 0.0, 0.0), (-1.0, 2.0, 0.0)),
    (1 / 6, 2 / 3, 1 / 6),
    (0.0, 0.5, 1.0),
    3,
)
RK4 = ButcherTableau(
    "rk4",
    ((0.0, 0.0, 0.0, 0.0), (0.5, 0.0, 0.0, 0.0), (0.0, 0.5, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0)),
    (1 / 6, 1 / 3, 1 / 3, 1 / 6),
    (0.0, 0.5, 0.5, 1.0),
    4,
)


INTEGRATORS = {t.name: t for t in (EULER, HEUN, RK3, RK4)}
"""The explicit Runge-Kutta methods by the names ``integrator=`` takes everywhere."""


def as_tableau(integrator: ButcherTableau | str) -> ButcherTableau:
    """The Butcher tableau of ``integrator``: one of :data:`INTEGRATORS` by name, or as given."""
    if isinstance(integrator, ButcherTableau):
        return integrator
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator = {integrator!r}: choose one of {sorted(INTEGRATORS)}")
    return INTEGRATORS[integrator]


def explicit_rk_step(
    f: ca.Function, dt: float, tableau: ButcherTableau = RK4, *, substeps: int = 1
) -> ca.Function:
    """One step of length ``dt`` of ``x_dot = f(x, *args)`` with inputs held constant.

    Parameters
    ----------
    f : casadi.Function
        ``f(x, *args) -> x_dot``; its first input is the state, the others are held.
    dt : float, s
        Step length; must be positive.
    tableau : ButcherTableau
        The method; RK4 by default.
    substeps : int
        Number of equal substeps inside one step.

    Returns
    -------
    casadi.Function
        ``step(x, *args) -> x_next`` with the same input names as ``f``.
    """
    if not dt > 0:
        raise ValueError(f"dt = {dt!r}: the step must be a positive time in seconds")
    if substeps < 1:
        raise ValueError(f"substeps = {substeps!r}: must be at least 1")
    sym = ca.MX if f.is_a("MXFunction") else ca.SX
    inputs = [sym.sym(f.name_in(k), f.sparsity_in(k)) for k in range(f.n_in())]
    x, args = inputs[0], inputs[1:]
    h = dt / substeps
    for _ in range(substeps):
        stages = []
        for i in range(len(tableau.b)):
            xi = x
            for j in range(i):
                if tableau.a[i][j] != 0:
                    xi = xi + h * tableau.a[i][j] * stages[j]
            stages.append(f(xi, *args))
        x = x + h * sum(bi * k for bi, k in zip(tableau.b, stages, strict=True) if bi != 0)
    names = [f.name_in(k) for k in range(f.n_in())]
    return ca.Function(f"{f.name()}_{tableau.name}", inputs, [x], names, ["x_next"])


def cvodes_step(
    f: ca.Function, dt: float, *, rtol: float = 1e-12, atol: float = 1e-12
) -> ca.Function:
    """One step of length ``dt`` with CasADi's adaptive cvodes (BDF/Adams), for reference accuracy.

    ``f(x, *args) -> x_dot``; returns ``step(x, *args) -> x_next`` with the other inputs
    held constant over the step.
    """
    if not dt > 0:
        raise ValueError(f"dt = {dt!r}: the step must be a positive time in seconds")
    x = ca.MX.sym("x", f.sparsity_in(0))
    args = [ca.MX.sym(f.name_in(k), f.sparsity_in(k)) for k in range(1, f.n_in())]
    held = ca.vertcat(*[ca.vec(a) for a in args]) if args else ca.MX(0, 1)
    # Rebuild the held arguments from one parameter vector, as the integrator wants.
    offsets = np.cumsum([0] + [a.numel() for a in args])
    unpacked = [
        ca.reshape(held[int(offsets[k]) : int(offsets[k + 1])], a.shape) for k, a in enumerate(args)
    ]
    ode = {"x": x, "p": held, "ode": f(x, *unpacked)}
    opts = {"reltol": rtol, "abstol": atol, "max_num_steps": 100000}
    integrator = ca.integrator(f"{f.name()}_cvodes", "cvodes", ode, 0.0, dt, opts)
    x_next = integrator(x0=x, p=held)["xf"]
    names = [f.name_in(k) for k in range(f.n_in())]
    return ca.Function(f"{f.name()}_cvodes_step", [x, *args], [x_next], names, ["x_next"])
