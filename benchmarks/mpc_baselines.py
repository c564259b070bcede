"""The linear MPC's speed baselines (issue #11, point 6): the same step, another QP route.

Both are :class:`rotoropt.LinearMpc` with only the QP solve replaced (its public hook
``LinearMpc.solve_qp``, with the QP's matrices from ``LinearMpc.qp``, a
:class:`rotoropt.mpc.CondensedQp`), so the reference preview, the disturbance estimate, the
references and the bookkeeping are the same code and the timings differ by the QP route
alone:

- :class:`SparseOsqpMpc`: OSQP on the sparse (non-condensed) formulation of the same QP,
  states and commands both variables, the dynamics as equality rows; same cost, soft
  rows with one relative slack per step, voltage rows, box, the same OSQP settings and
  the same shifted warm start (primal and dual).
- :class:`TinyMpcMpc`: TinyMPC's Python package (optional, pip ``tinympc``) on the
  problem without the soft and voltage rows it has no form for: the hover model's ``A``,
  ``B``, the diagonal stage weights, the input box, the same references. Its terminal
  weight is its own infinite-horizon Riccati solution, and its prediction has no
  disturbance term (``fdyn`` is fixed at set-up), so the estimate acts only through the
  references.
"""

from __future__ import annotations

import numpy as np
import osqp
import scipy.sparse as sp

import rotoropt
from rotoropt.model import N_BODY_STATES, ROTOR_SPEEDS
from rotoropt.mpc import CondensedQp, QpAnswer

__all__ = ["SparseOsqpMpc", "TinyMpcMpc"]

_INFINITY = 1e30
# OSQP statuses whose iterate may be applied, as the MPC's own OSQP route reads them.
_USABLE = {
    osqp.SolverStatus.OSQP_SOLVED,
    osqp.SolverStatus.OSQP_SOLVED_INACCURATE,
    osqp.SolverStatus.OSQP_MAX_ITER_REACHED,
    osqp.SolverStatus.OSQP_TIME_LIMIT_REACHED,
}


def _shift(offset: int, width: int, count: int) -> np.ndarray:
    last = np.arange(width * (count - 1), width * count)
    return offset + np.concatenate([np.arange(width, width * count), last])


class SparseOsqpMpc(rotoropt.LinearMpc):
    """:class:`rotoropt.LinearMpc` whose QP is OSQP on the sparse formulation."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("solver", "osqp")
        super().__init__(*args, **kwargs)
        self._sparse = _SparseQp(self.qp, self.config)

    def reset(self, *args, **kwargs) -> None:
        super().reset(*args, **kwargs)
        if hasattr(self, "_sparse"):
            self._sparse.reset()

    def solve_qp(self, z: np.ndarray) -> QpAnswer:
        return self._sparse.solve(*self.qp.split(z))


def _constraints(qp: CondensedQp):
    """``(matrix, n_c, voltage bounds)``: the rows on ``(X, S, sigma)``: dynamics, soft
    rows (upper, lower), ``sigma >= 0``, voltage rows (with the actuator lag) and box."""
    horizon, (nx, n) = qp.horizon, qp.b.shape
    n_x, n_u, n_s = nx * horizon, n * horizon, horizon
    # Dynamics x_{k+1} - A x_k - B u_k = E d (x_0 on the right-hand side of row 0).
    shift = sp.kron(sp.eye(horizon, k=-1), qp.a)
    dynamics = sp.hstack(
        [
            sp.identity(n_x) - shift,
            -sp.kron(sp.identity(horizon), qp.b),
            sp.csc_matrix((n_x, n_s)),
        ]
    )
    c = qp.soft_matrix / qp.soft_limits[:, None]
    soft = sp.kron(sp.identity(horizon), c)
    spread = sp.kron(sp.identity(horizon), np.ones((len(c), 1)))
    zeros_u = sp.csc_matrix((soft.shape[0], n_u))
    blocks = [
        dynamics,
        sp.hstack([soft, zeros_u, -spread]),
        sp.hstack([soft, zeros_u, spread]),
        sp.hstack([sp.csc_matrix((n_s, n_x + n_u)), sp.identity(n_s)]),
    ]
    volt_bounds = (np.zeros(0), np.zeros(0))
    if qp.voltage_slopes is not None:
        a_c, a_s = qp.voltage_slopes
        # v_k = a_c u_k + a_s s_k: s_0 measured (in the bounds), s_k of x_k (k >= 1).
        pick = sp.kron(
            sp.eye(horizon, k=-1),
            sp.hstack([sp.csc_matrix((n, N_BODY_STATES)), sp.diags(a_s)]),
        )
        blocks.append(
            sp.hstack(
                [pick, sp.kron(sp.identity(horizon), sp.diags(a_c)), sp.csc_matrix((n_u, n_s))]
            )
        )
        volt_bounds = qp.voltage_bounds
    blocks.append(
        sp.hstack([sp.csc_matrix((n_u, n_x)), sp.identity(n_u), sp.csc_matrix((n_u, n_s))])
    )
    return sp.vstack(blocks, format="csc"), soft.shape[0], volt_bounds


class _SparseQp:
    """The condensed QP ``qp`` with the states kept as variables and the dynamics as
    equality rows, set up once in OSQP with the MPC's settings."""

    def __init__(self, qp: CondensedQp, cfg: rotoropt.mpc.MpcConfig) -> None:
        self.qp = qp
        horizon, (nx, n) = qp.horizon, qp.b.shape
        n_x, n_u, n_s = nx * horizon, n * horizon, horizon
        self._sizes = (n_x, n_u, n_s)
        q_bar = sp.block_diag([qp.stage_weight] * (horizon - 1) + [qp.terminal_weight])
        r_bar = cfg.weights.input * sp.identity(n_u)
        hessian = sp.block_diag([q_bar, r_bar, cfg.weights.slack * sp.identity(n_s)], "csc")
        matrix, n_c, (volt_low, volt_high) = _constraints(qp)
        inf, one = np.full(n_c, _INFINITY), np.ones(n_c)
        box_low, box_high = (np.tile(bound, horizon) for bound in qp.box)
        self._low = np.concatenate([np.zeros(n_x), -inf, -one, np.zeros(n_s), volt_low, box_low])
        self._high = np.concatenate(
            [np.zeros(n_x), one, inf, np.full(n_s, _INFINITY), volt_high, box_high]
        )
        self._volt_bounds = (volt_low, volt_high)
        self._q = np.concatenate([np.zeros(n_x + n_u), np.full(n_s, cfg.weights.slack_linear)])
        self._q_bar, self._r_in = q_bar.tocsr(), cfg.weights.input
        settings = cfg.osqp_settings(check_termination=1)
        settings.update(adaptive_rho=True, adaptive_rho_interval=50)
        self._solver = osqp.OSQP()
        self._solver.setup(
            sp.triu(hessian, format="csc"), self._q, matrix, self._low, self._high, **settings
        )
        self._core = self._solver._solver
        n_v = len(volt_low)
        self._rows = (n_x, n_c, n_s, n_v)
        self._shift_x = np.concatenate(
            [_shift(0, nx, horizon), _shift(n_x, n, horizon), _shift(n_x + n_u, 1, horizon)]
        )
        c = len(qp.soft_limits)
        pieces = [
            _shift(0, nx, horizon),
            _shift(n_x, c, horizon),
            _shift(n_x + n_c, c, horizon),
            _shift(n_x + 2 * n_c, 1, horizon),
        ]
        if n_v:
            pieces.append(_shift(n_x + 2 * n_c + n_s, n, horizon))
        pieces.append(_shift(n_x + 2 * n_c + n_s + n_v, n, horizon))
        self._shift_y = np.concatenate(pieces)
        self._y0 = np.zeros(len(self._low))
        self._y0[n_x + 2 * n_c : n_x + 2 * n_c + n_s] = -cfg.weights.slack_linear
        self.reset()

    def reset(self) -> None:
        """Cold start: zero plan, the L1 weight on the slack bounds' duals."""
        self._warm = (np.zeros(len(self._q)), self._y0)

    def solve(self, x0, d, x_ref, s_ref) -> QpAnswer:
        """The answer for one step's parts of ``z`` (:meth:`CondensedQp.split`)."""
        qp, (n_x, n_u, n_s) = self.qp, self._sizes
        horizon, n = s_ref.shape
        self._q[:n_x] = -(self._q_bar @ x_ref.ravel())
        self._q[n_x : n_x + n_u] = -self._r_in * s_ref.ravel()
        rhs = np.tile(qp.e @ d, horizon)
        rhs[: len(x0)] += qp.a @ x0
        self._low[:n_x] = self._high[:n_x] = rhs
        _, n_c, _, n_v = self._rows
        if n_v:
            v0 = n_x + 2 * n_c + n_s
            a_s = qp.voltage_slopes[1]
            self._low[v0 : v0 + n] = self._volt_bounds[0][:n] - a_s * x0[ROTOR_SPEEDS]
            self._high[v0 : v0 + n] = self._volt_bounds[1][:n] - a_s * x0[ROTOR_SPEEDS]
        self._core.update_data_vec(q=self._q, l=self._low, u=self._high)
        self._core.warm_start(*self._warm)
        self._core.solve()
        info, x, y = self._core.info, self._core.solution.x, self._core.solution.y
        plan = None
        if info.status_val in _USABLE and np.isfinite(x).all():
            self._warm = (x[self._shift_x], y[self._shift_y])
            plan = x[n_x : n_x + n_u].reshape(horizon, n).copy()
        return QpAnswer(
            plan=plan,
            sigma=np.zeros(n_s) if plan is None else np.maximum(x[n_x + n_u :], 0),
            status=str(info.status),
            capped=plan is not None and info.status_val == osqp.SolverStatus.OSQP_MAX_ITER_REACHED,
            time_limited=False,
            iterations=int(info.iter),
            residual=float(info.prim_res),
        )


class TinyMpcMpc(rotoropt.LinearMpc):
    """:class:`rotoropt.LinearMpc` whose QP is TinyMPC's (box only, see the module notes)."""

    def __init__(self, *args, rho: float = 1.0, check_termination: int = 5, **kwargs) -> None:
        import tinympc

        kwargs.setdefault("solver", "osqp")
        super().__init__(*args, **kwargs)
        horizon, n = self.config.horizon, self.n_rotors
        cfg = self.config
        self._tiny = tinympc.TinyMPC()
        # N knot points: states x_0..x_N, commands u_0..u_{N-1}, as this MPC's horizon.
        self._tiny.setup(
            self.qp.a,
            self.qp.b,
            self.qp.stage_weight,
            self.qp.input_weight,
            horizon + 1,
            rho=rho,
            u_min=self.qp.box[0],
            u_max=self.qp.box[1],
            max_iter=cfg.max_iter,
            abs_pri_tol=cfg.tolerance,
            abs_dua_tol=cfg.tolerance,
            check_termination=check_termination,
        )
        self._x_ref = np.zeros((self.n_states, horizon + 1), order="F")
        self._u_ref = np.zeros((n, horizon), order="F")

    def solve_qp(self, z: np.ndarray) -> QpAnswer:
        horizon, n = self.config.horizon, self.n_rotors
        x0, _, x_ref, s_ref = self.qp.split(z)
        self._x_ref[:, 0] = x0
        self._x_ref[:, 1:] = x_ref.T
        self._u_ref[:] = s_ref.T
        self._tiny.set_x0(x0)
        self._tiny.set_x_ref(self._x_ref)
        self._tiny.set_u_ref(self._u_ref)
        solution = self._tiny.solve()
        plan = np.asarray(solution["controls_all"], dtype=float).reshape(horizon, n)
        raw = self._tiny._solver.solution
        return QpAnswer(
            plan=plan.copy(),
            sigma=np.zeros(horizon),
            status="solved" if raw.solved else "unsolved",
            capped=not raw.solved,
            time_limited=False,
            iterations=int(raw.iter),
            residual=0.0,
        )
