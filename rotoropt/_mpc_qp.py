r"""The linear MPC's condensed QP in OSQP: set up once, vectors per step, shifted warm start.

The QP (see :mod:`rotoropt._lmpc`) is over the commands ``S = (s_c,0..s_c,N-1)`` and
one relative slack per step. The Hessian and the constraint matrix are fixed; each
step only the vectors change (``update_data_vec``), and the warm start is the previous
answer shifted by one step (primal and dual, the last step repeated), so on a smooth
reference the QP starts next to its answer (5 ADMM iterations on the Crazyflie circle
instead of 10-15 from the unshifted one). Constraint entries far below their row's
largest (the rotor lag's memory of old commands) are dropped.

OSQP adapts its ``rho`` (a refactorisation, about 0.2 ms) only within a solve that has
run ``rho_interval`` iterations: smooth steps keep the factorisation, hard ones (a 2 m
step at the tilt limit) get a fitting penalty.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp

from ._mpc_condense import sparsify

__all__ = ["CondensedQp", "QpAnswer"]

_OK = (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
_CAPPED = (osqp.SolverStatus.OSQP_MAX_ITER_REACHED, osqp.SolverStatus.OSQP_TIME_LIMIT_REACHED)
# OSQP reads bounds at or beyond this value as infinite (OSQP_INFTY).
_INFINITY = 1e30
# Constraint entries below this fraction of their row's largest are dropped: the rotor
# lag's memory (e^-3 per step at 50 Hz) of commands many steps back. A row changes by
# < 1e-9 of its size, far below OSQP's tolerance.
_ROW_PRUNE = 1e-9


def _shift(offset: int, width: int, count: int) -> np.ndarray:
    """Indices that move ``count`` blocks of ``width`` one block forward, the last kept."""
    last = np.arange(width * (count - 1), width * count)
    return offset + np.concatenate([np.arange(width, width * count), last])


@dataclass(frozen=True, eq=False)
class QpAnswer:
    """One solve: the plan in commands, the slacks and the solver's report."""

    plan: np.ndarray | None
    """Commands ``S`` (N, n), or ``None`` when the solver gave no finite answer."""
    sigma: np.ndarray
    """Relative slacks (N,) (zeros without an answer)."""
    status: str
    capped: bool
    """Stopped at the iteration or time cap (the iterate is ``plan``)."""
    iterations: int
    residual: float
    """Primal residual ``|A z - proj(A z)|_inf``."""


class CondensedQp:
    """The condensed QP, set up once in OSQP; each :meth:`solve` updates vectors only.

    Parameters
    ----------
    hessian : (nN, nN) array
        Hessian in the commands ``S``.
    soft : (n_c, nN) array
        Soft rows relative to their limits, ``c / limit = soft @ S + free``; ``rows_per_step``
        of them per step, one slack per step.
    volt : (n_v, nN) array
        Hard voltage rows on ``S`` (``n_v`` = 0 or ``nN``), bounds ``volt_bounds``.
    box : ((n,), (n,)) arrays
        Rotor box on each command.
    slack, slack_linear : float
        Quadratic and L1 weights on the slacks.
    settings : dict
        OSQP settings.
    rho_interval : int, optional
        Turns on OSQP's adaptive rho, checked every ``rho_interval`` iterations.
    """

    def __init__(self, hessian, soft, volt, *, horizon: int, rows_per_step: int, box,
                 volt_bounds, slack: float, slack_linear: float,
                 settings: dict, rho_interval: int | None = None) -> None:  # fmt: skip
        n = len(box[0])
        self.horizon, self.n = horizon, n
        n_u, n_c, n_v, n_s = n * horizon, soft.shape[0], volt.shape[0], horizon
        self.sizes = (n_u, n_c, n_s, n_v)
        self.hessian = sp.block_diag(
            [sp.csc_matrix(hessian), slack * sp.identity(n_s)], format="csc"
        )
        g = sparsify(soft, _ROW_PRUNE)
        spread = sp.kron(sp.identity(horizon), np.ones((rows_per_step, 1)), format="csc")
        none = sp.csc_matrix((n_v, n_s))
        # Rows: c / limit - sigma <= 1, c / limit + sigma >= -1, sigma >= 0, voltage, box.
        self.matrix = sp.vstack(
            [
                sp.hstack([g, -spread]),
                sp.hstack([g, spread]),
                sp.hstack([sp.csc_matrix((n_s, n_u)), sp.identity(n_s)]),
                sp.hstack([sparsify(volt, _ROW_PRUNE), none]),
                sp.hstack([sp.identity(n_u), sp.csc_matrix((n_u, n_s))]),
            ],
            format="csc",
        )
        inf, one = np.full(n_c, _INFINITY), np.ones(n_c)
        box_low, box_high = np.tile(box[0], horizon), np.tile(box[1], horizon)
        volt_low, volt_high = volt_bounds if n_v else (np.zeros(0), np.zeros(0))
        self._bounds = (
            np.concatenate([-inf, -one, np.zeros(n_s), volt_low, box_low]),
            np.concatenate([one, inf, np.full(n_s, _INFINITY), volt_high, box_high]),
        )
        self._low, self._high = self._bounds[0].copy(), self._bounds[1].copy()
        self._q = np.concatenate([np.zeros(n_u), np.full(n_s, slack_linear)])
        if rho_interval is not None:
            settings = {**settings, "adaptive_rho": True, "adaptive_rho_interval": rho_interval}
        self._solver = osqp.OSQP()
        self._solver.setup(
            sp.triu(self.hessian, format="csc"),
            self._q,
            self.matrix,
            self._low,
            self._high,
            **settings,
        )
        # OSQP counts the set-up in the first solve's run time; solve once here so the
        # time limit of the first control step is not spent already.
        self._solver.solve(raise_error=False)
        self._core = getattr(self._solver, "_solver", None)
        # Dual warm start: sigma >= 0 rows hold the L1 weight (slow for ADMM to build).
        self._y0 = np.zeros(len(self._low))
        self._y0[2 * n_c : 2 * n_c + n_s] = -slack_linear
        c = rows_per_step
        self._shift_x = np.concatenate([_shift(0, n, horizon), _shift(n_u, 1, horizon)])
        pieces = [_shift(0, c, horizon), _shift(n_c, c, horizon), _shift(2 * n_c, 1, horizon)]
        if n_v:
            pieces.append(_shift(2 * n_c + n_s, n, horizon))
        pieces.append(_shift(2 * n_c + n_s + n_v, n, horizon))
        self._shift_y = np.concatenate(pieces)
        self.reset()

    def reset(self) -> None:
        """Cold warm start: zero plan, the L1 weight on the slack bounds' duals."""
        self._warm = (np.zeros(len(self._q)), self._y0)

    def solve(self, gradient, soft_free, volt_free) -> QpAnswer:
        """Solve with the gradient in ``S`` and the input-free parts of the soft and the
        voltage rows; warm-started from the last answer shifted by one step."""
        n_u, n_c, n_s, n_v = self.sizes
        low, high = self._bounds
        self._q[:n_u] = gradient
        self._high[:n_c] = high[:n_c] - soft_free
        self._low[n_c : 2 * n_c] = low[n_c : 2 * n_c] - soft_free
        if n_v:
            v0 = 2 * n_c + n_s
            self._low[v0 : v0 + n_v] = low[v0 : v0 + n_v] - volt_free
            self._high[v0 : v0 + n_v] = high[v0 : v0 + n_v] - volt_free
        info, x, y = self._run(*self._warm)
        status = info.status_val
        capped = status in _CAPPED
        if (status in _OK or capped) and x is not None and np.isfinite(x).all():
            self._warm = (x[self._shift_x], y[self._shift_y])
            plan = x[:n_u].reshape(self.horizon, self.n).copy()
            sigma = np.maximum(x[n_u:], 0.0)
        else:
            self.reset()
            plan, sigma, capped = None, np.zeros(n_s), False
        return QpAnswer(
            plan=plan,
            sigma=sigma,
            status=str(info.status),
            capped=capped,
            iterations=int(info.iter),
            residual=float(info.prim_res),
        )

    def _run(self, x0, y0):
        """Warm start, update the vectors and solve; ``(info, x, y)``."""
        core = self._core
        if core is None:  # pragma: no cover - other osqp versions
            self._solver.warm_start(x=x0, y=y0)
            self._solver.update(q=self._q, l=self._low, u=self._high)
            result = self._solver.solve(raise_error=False)
            return result.info, result.x, result.y
        core.update_data_vec(q=self._q, l=self._low, u=self._high)
        core.warm_start(x0, y0)
        core.solve()
        return core.info, core.solution.x, core.solution.y
