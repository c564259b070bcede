r"""The linear MPC's condensed QP in OSQP: set up once, vectors per step, shifted warm start.

The QP (:class:`~rotoropt.mpc.CondensedQp`) is over the commands ``S = (s_c,0..s_c,N-1)`` and
one relative slack per step. The Hessian and the constraint matrix are fixed; each
step only the vectors change (``update_data_vec``), and the warm start is the previous
answer shifted by one step (primal and dual, the last step repeated), so on a smooth
reference the QP starts next to its answer (5 ADMM iterations on the Crazyflie circle
instead of 10-15 from the unshifted one). Constraint entries far below their row's
largest (the rotor lag's memory of old commands) are dropped.

OSQP adapts its ``rho`` (a refactorisation, about 0.2 ms) only within a solve that has
run ``rho_interval`` iterations: smooth steps keep the factorisation, hard ones (a 2 m
step at the tilt limit) get a fitting penalty. The adaptation is by iteration count,
never by time, and :meth:`CondensedOsqp.reset` restores the configured ``rho``, so a
flight's solves depend only on the flight's own inputs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp

from rotoropt.mpc._condense import sparsify
from rotoropt.mpc._osqp_call import report, solver_output_to_log, update_failed

__all__ = ["CondensedOsqp", "QpAnswer", "condensed_osqp"]

# OSQP reads bounds at or beyond this value as infinite (OSQP_INFTY).
_INFINITY = 1e30
# Constraint entries below this fraction of their row's largest are dropped: the rotor
# lag's memory (e^-3 per step at 50 Hz) of commands many steps back. A row changes by
# < 1e-9 of its size, far below OSQP's tolerance.
_ROW_PRUNE = 1e-9
# OSQP adapts rho (a refactorisation, about 0.2 ms) only within a solve that has run this
# many iterations: smooth steps (5 iterations from the shifted warm start) keep the
# factorisation; hard ones (2 m steps at the tilt limit, often capped) converge faster.
_RHO_INTERVAL = 50
# Termination checked after every ADMM iteration, not every fifth: from the shifted warm
# start one iteration already meets the tolerance on smooth references (Crazyflie circle:
# 1 iteration, 0.15 ms median, against 5 iterations and 0.26 ms checking every fifth, in
# the same run; RMSE 0.49 against 0.38 mm, 2 m steps alike: 35.5 deg peak tilt, 1.42 s).
_CHECK_TERMINATION = 1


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
    """The solver's status text (``"solved"`` when solved to its tolerance)."""
    capped: bool
    """Stopped by the iteration budget (the iterate is ``plan``)."""
    time_limited: bool
    """Stopped by the opt-in real-time cap (the iterate is ``plan``)."""
    iterations: int
    """Solver iterations (0 for the unconstrained answer)."""
    residual: float
    """Primal residual ``|A z - proj(A z)|_inf``."""


class CondensedOsqp:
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
        self._volt_bounds = (np.asarray(volt_low, float), np.asarray(volt_high, float))
        self._bounds = (
            np.concatenate([-inf, -one, np.zeros(n_s), volt_low, box_low]),
            np.concatenate([one, inf, np.full(n_s, _INFINITY), volt_high, box_high]),
        )
        self._low, self._high = self._bounds[0].copy(), self._bounds[1].copy()
        self._q = np.concatenate([np.zeros(n_u), np.full(n_s, slack_linear)])
        if rho_interval is not None:
            settings = {**settings, "adaptive_rho": True, "adaptive_rho_interval": rho_interval}
        self._rho = float(settings["rho"])
        self._real_time = settings["time_limit"] if settings["time_limit"] < 1e9 else None
        self._solver = osqp.OSQP()
        with solver_output_to_log():
            self._solver.setup(
                sp.triu(self.hessian, format="csc"),
                self._q,
                self.matrix,
                self._low,
                self._high,
                **settings,
            )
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

    def set_box(self, low: np.ndarray, high: np.ndarray, released: np.ndarray) -> None:
        """Input box (n,) per command, and the rotors (n,) bool whose voltage rows are
        released (a failed rotor's); takes effect at the next :meth:`solve`."""
        n_u, n_c, n_s, n_v = self.sizes
        box = slice(2 * n_c + n_s + n_v, 2 * n_c + n_s + n_v + n_u)
        for bounds, value in ((self._bounds[0], low), (self._bounds[1], high)):
            bounds[box] = np.tile(value, self.horizon)
        self._low[box], self._high[box] = self._bounds[0][box], self._bounds[1][box]
        if n_v:
            rows = slice(2 * n_c + n_s, 2 * n_c + n_s + n_v)
            free = np.tile(np.asarray(released, dtype=bool), self.horizon)
            self._bounds[0][rows] = np.where(free, -_INFINITY, self._volt_bounds[0])
            self._bounds[1][rows] = np.where(free, _INFINITY, self._volt_bounds[1])

    def reset(self) -> None:
        """Cold warm start (zero plan, the L1 weight on the slack bounds' duals) and the
        configured ``rho``: what an earlier flight adapted is forgotten."""
        self._warm = (np.zeros(len(self._q)), self._y0)
        with solver_output_to_log():
            self._solver.update_settings(rho=self._rho)

    def seed(self, plan: np.ndarray) -> None:
        """Warm start from a plan (N, n) found without OSQP (the unconstrained answer),
        shifted by one step, zero slacks; the duals of the L1 slack weight as at a reset."""
        x = np.concatenate([np.asarray(plan, dtype=float).ravel(), np.zeros(self.horizon)])
        self._warm = (x[self._shift_x], self._y0)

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
        with solver_output_to_log():
            info, x, y = self._run(*self._warm)
        solved = report(info, self._real_time)
        if solved.usable and x is not None and np.isfinite(x).all():
            self._warm = (x[self._shift_x], y[self._shift_y])
            plan = x[:n_u].reshape(self.horizon, self.n).copy()
            sigma = np.maximum(x[n_u:], 0.0)
        else:
            # Cold start next time, but keep the adapted rho: that is part of this flight.
            self._warm = (np.zeros(len(self._q)), self._y0)
            plan, sigma = None, np.zeros(n_s)
        return QpAnswer(
            plan=plan,
            sigma=sigma,
            status=solved.status,
            capped=plan is not None and solved.iteration_limited,
            time_limited=plan is not None and solved.time_limited,
            iterations=solved.iterations,
            residual=solved.residual,
        )

    def _run(self, x0, y0):
        """Warm start, update the vectors and solve; ``(info, x, y)``."""
        core = self._core
        if core is None:  # pragma: no cover - other osqp versions
            self._solver.warm_start(x=x0, y=y0)
            self._solver.update(q=self._q, l=self._low, u=self._high)
            result = self._solver.solve(raise_error=False)
            return result.info, result.x, result.y
        if update_failed(core.update_data_vec(q=self._q, l=self._low, u=self._high)):
            return core.info, None, None
        core.warm_start(x0, y0)
        core.solve()
        return core.info, core.solution.x, core.solution.y


def condensed_osqp(qp, config, hessian=None, soft=None, voltage=None) -> CondensedOsqp:
    """The :class:`CondensedOsqp` of a :class:`~rotoropt.mpc.CondensedQp` ``qp`` with
    ``config``'s slack weights and OSQP settings; ``hessian``, ``soft`` and ``voltage``
    replace ``qp``'s (the time-varying QP of ``linearisation="plan"``)."""
    horizon = qp.horizon
    return CondensedOsqp(
        qp.hessian if hessian is None else hessian,
        qp.soft if soft is None else soft,
        qp.voltage if voltage is None else voltage,
        horizon=horizon,
        rows_per_step=len(qp.soft) // horizon,
        box=qp.box,
        volt_bounds=qp.voltage_bounds,
        slack=config.weights.slack,
        slack_linear=config.weights.slack_linear,
        settings=config.osqp_settings(check_termination=_CHECK_TERMINATION),
        rho_interval=_RHO_INTERVAL,
    )
