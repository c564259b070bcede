"""Linear MPC on the hover linearisation, a condensed QP solved with OSQP.

Formulation (heading coordinates, see :mod:`rotoropt._mpc_common`): the state is
the 12-vector relative to the vehicle's own position and yaw, the inputs are the
relative rotor speed-squared deviations ``s`` (thrust and moments are linear in
them). With ``x_{k+1} = A x_k + B s_k + E d`` (``d`` a constant acceleration
disturbance, estimated online) the states are eliminated (condensing):
``X = Phi x_0 + Gamma S + Psi d``, so the QP has only the ``n N`` inputs and one
slack per soft state limit and step as variables:

.. math::

    \\min_{S, \\sigma} \\sum_{k=1}^{N} \\|x_k - r_k\\|^2_{Q_k}
        + \\sum_{k=0}^{N-1} \\|s_k - s^{ref}_k\\|^2_R + \\rho \\|\\sigma\\|^2
    \\quad \\text{s.t.} \\quad s_{min} \\le s_k \\le s_{max},
    \\quad |c_j x_k - \\sigma_{jk}| \\le \\bar c_j

with ``Q_N`` the discrete Riccati solution (so the unconstrained MPC is the LQR)
and soft limits on roll, pitch and the body speeds. The Hessian and the
constraint matrix are built once; each step only updates ``q``, ``l`` and ``u``.

Offset-free: the disturbance ``d`` (body and angular accelerations) is estimated
from the one-step prediction error with a first-order filter, enters the
prediction and shifts the state and input references to the equilibrium that
cancels it, so a constant wind or a mass error leaves no steady-state offset.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np
import osqp
import scipy.linalg
import scipy.sparse as sp

from ._frames import rot_z
from ._model import Model
from ._mpc_common import (
    DISTURBANCE_ROWS,
    SOFT_ROWS,
    BufferedFunction,
    HoverModel,
    MpcConfig,
    MpcStatistics,
    ReferencePreview,
    heading_state,
    statistics,
    wrap_expr,
)
from ._vehicle import Vehicle

__all__ = ["LinearMpc", "MpcStep"]

_OK = (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
_CAPPED = (osqp.SolverStatus.OSQP_MAX_ITER_REACHED, osqp.SolverStatus.OSQP_TIME_LIMIT_REACHED)


@dataclass(frozen=True, eq=False)
class MpcStep:
    """One solved control step (returned by :meth:`LinearMpc.solve`)."""

    inputs: np.ndarray
    """Planned relative speed-squared deviations (N, n), as the QP returned them (inside
    the box up to the solver tolerance)."""
    omega: np.ndarray
    """Rotor speed command (n,) rad/s: the first planned input, clipped into the box."""
    slack: np.ndarray
    """Slacks (N, 5) of the soft limits on roll, pitch and the three velocities."""
    x0: np.ndarray
    """The measured state in heading coordinates (12,)."""
    disturbance: np.ndarray
    """The disturbance estimate used (6,)."""
    status: str
    """The QP solver's status text."""
    iterations: int
    residual: float
    """The QP's primal residual ``|A z - proj(A z)|_inf`` (constraint violation)."""
    failed: bool
    """True when the solver failed and the shifted previous plan was applied."""


class LinearMpc:
    """Linear MPC on the hover linearisation (OSQP), a controller for ``rotoropt.fly``.

    Parameters
    ----------
    vehicle_or_model : Vehicle or Model
        The controller's model of the vehicle.
    config : MpcConfig
        Horizon, rate, weights, soft limits, solver caps.
    reference : Reference, optional
        Trajectory to preview over the horizon (``sample(time)``); without it the
        current reference row is extrapolated with its velocity and acceleration.

    Notes
    -----
    Controller protocol: :attr:`rate` (Hz), :meth:`reset` and ``mpc(t, state, row)``
    returning the rotor speed command (n,) rad/s. :meth:`statistics` reports solve
    times, failures (steps that fell back to the shifted previous plan) and
    iteration-capped steps.
    """

    def __init__(
        self,
        vehicle_or_model: Vehicle | Model,
        *,
        config: MpcConfig | None = None,
        reference=None,
    ) -> None:
        model = vehicle_or_model if isinstance(vehicle_or_model, Model) else Model(vehicle_or_model)
        self.model = model
        self.config = config = config or MpcConfig()
        self.hover = hover = HoverModel(model, config.dt)
        self.preview = ReferencePreview(config.horizon, config.dt, reference)
        n, horizon = model.n_rotors, config.horizon
        self.n_rotors = n
        q = config.weights.state_matrix()
        r = config.weights.input * np.eye(n)
        self.terminal = scipy.linalg.solve_discrete_are(hover.a, hover.b, q, r)
        self.lqr_gain = np.linalg.solve(
            r + hover.b.T @ self.terminal @ hover.b, hover.b.T @ self.terminal @ hover.a
        )
        self._build(q, r)
        self._s_low, self._s_high = hover.input_bounds(config.omega_min)
        if np.any(self._s_low > 0) or np.any(self._s_high < 0):
            raise ValueError(
                f"{model.vehicle.name}: hover rotor speeds {hover.omega_hover} lie outside "
                f"[omega_min, omega_max] = [{config.omega_min}, {model.omega_max}] rad/s"
            )
        self._setup_solver(horizon, n)
        self._alpha = (
            0.0
            if config.disturbance_time_constant is None
            else 1.0 - math.exp(-config.dt / config.disturbance_time_constant)
        )
        self._vectors = BufferedFunction(self._vector_function())
        self._matrix = self._vector_matrix()
        self._q = np.zeros(self._n_u + self._n_s)
        self._low = np.concatenate([-self._soft_limits, self._box_low])
        self._high = np.concatenate([self._soft_limits, self._box_high])
        self.reset()

    # ---------------------------------------------------------------- set-up
    @property
    def rate(self) -> float:
        """Control rate (Hz)."""
        return self.config.rate

    def _build(self, q: np.ndarray, r: np.ndarray) -> None:
        hover, horizon, n = self.hover, self.config.horizon, self.n_rotors
        a, b, e = hover.a, hover.b, hover.e
        powers = [np.eye(12)]
        for _ in range(horizon):
            powers.append(a @ powers[-1])
        phi = np.vstack(powers[1:])
        gamma = np.zeros((12 * horizon, n * horizon))
        psi = np.zeros((12 * horizon, 6))
        for k in range(1, horizon + 1):
            for j in range(k):
                gamma[12 * (k - 1) : 12 * k, n * j : n * (j + 1)] = powers[k - 1 - j] @ b
            psi[12 * (k - 1) : 12 * k] = sum(powers[i] for i in range(k)) @ e
        weights = [q] * (horizon - 1) + [self.terminal]
        q_bar = scipy.linalg.block_diag(*weights)
        self._gq = gamma.T @ q_bar
        self._hessian = self._gq @ gamma + np.kron(np.eye(horizon), r)
        self._phi, self._gamma, self._psi = phi, gamma, psi
        self._r_diag = np.tile(np.diag(r), horizon)
        soft = np.array([12 * k + row for k in range(horizon) for row in SOFT_ROWS])
        self._soft = soft
        self._soft_limits = np.tile(self.config.soft_limits(), horizon)

    def _setup_solver(self, horizon: int, n: int) -> None:
        cfg = self.config
        n_u, n_s = n * horizon, len(self._soft)
        hessian = sp.block_diag(
            [sp.csc_matrix(self._hessian), cfg.weights.slack * sp.identity(n_s)], format="csc"
        )
        soft_rows = sp.hstack([sp.csc_matrix(self._gamma[self._soft]), -sp.identity(n_s)])
        box_rows = sp.hstack([sp.identity(n_u), sp.csc_matrix((n_u, n_s))])
        self._constraints = sp.vstack([soft_rows, box_rows], format="csc")
        self._n_u, self._n_s = n_u, n_s
        self._box_low = np.tile(self._s_low, horizon)
        self._box_high = np.tile(self._s_high, horizon)
        self._solver = osqp.OSQP()
        self._solver.setup(
            sp.triu(hessian, format="csc"),
            np.zeros(n_u + n_s),
            self._constraints,
            np.concatenate([-self._soft_limits, self._box_low]),
            np.concatenate([self._soft_limits, self._box_high]),
            **cfg.osqp_settings(),
        )
        # OSQP counts the set-up in the first solve's run time; solve once here so the
        # time limit of the first control step is not spent already.
        self._solver.solve(raise_error=False)

    # --------------------------------------------------------------- running
    def set_reference(self, reference) -> None:
        """Preview ``reference`` (``sample(time)``) over the horizon from now on."""
        self.preview = ReferencePreview(self.config.horizon, self.config.dt, reference)

    def reset(self, model: Model | None = None, x0: np.ndarray | None = None) -> None:
        """Forget the previous plan, the disturbance estimate and the statistics.

        ``model`` (the plant's model, from ``fly``) must have the same number of rotors.
        """
        if model is not None and model.n_rotors != self.n_rotors:
            raise ValueError(
                f"the MPC was built for {self.n_rotors} rotors, the plant has {model.n_rotors}"
            )
        self.disturbance = np.zeros(6)
        self._plan = np.zeros((self.config.horizon, self.n_rotors))
        self._previous: tuple[np.ndarray, np.ndarray, float, np.ndarray] | None = None
        self._times: list[float] = []
        self._iterations: list[int] = []
        self._failures = 0
        self._limited = 0
        self.last_step: MpcStep | None = None

    def __call__(self, t: float, state: np.ndarray, reference_row: np.ndarray) -> np.ndarray:
        """Rotor speed command (n,) rad/s for the measured ``state`` (12,) at time ``t``."""
        start = time.perf_counter()
        state = np.asarray(state, dtype=float)[:12]
        rows = self.preview.rows(t, np.asarray(reference_row, dtype=float))
        step = self.solve(state, rows, estimate=True)
        self._times.append(time.perf_counter() - start)
        self.last_step = step
        return step.omega

    def _vector_function(self) -> ca.Function:
        """``(state, rows, x_prev, s_prev, psi_prev, p_prev, d, alpha) -> z``.

        One call per step: the disturbance update from the last one-step prediction
        error and the references in heading coordinates, stacked as
        ``z = [x0, d, x_ref[1..N], s_ref[0..N-1]]``.
        """
        hover, horizon, n = self.hover, self.config.horizon, self.n_rotors
        sym = ca.SX
        state, rows_flat = sym.sym("state", 12), sym.sym("rows", 11 * (horizon + 1))
        x_prev, s_prev = sym.sym("x_prev", 12), sym.sym("s_prev", n)
        psi_prev, p_prev = sym.sym("psi_prev"), sym.sym("p_prev", 3)
        d, alpha = sym.sym("d", 6), sym.sym("alpha")
        # Disturbance estimate: the measured state in the previous step's heading
        # coordinates against the linear model's one-step prediction.
        now = heading_state(state)
        measured = ca.vertcat(
            rot_z(psi_prev)[:2, :2] @ (state[0:2] - p_prev[0:2]),
            state[2] - p_prev[2],
            now[3:8],
            wrap_expr(state[8] - psi_prev),
            now[9:12],
        )
        predicted = ca.DM(hover.a) @ x_prev + ca.DM(hover.b) @ s_prev + ca.DM(hover.e) @ d
        rows_idx = list(DISTURBANCE_ROWS)
        innovation = (measured - predicted)[rows_idx]
        d_new = d + alpha * ca.DM(np.linalg.pinv(hover.e[rows_idx])) @ innovation
        rows = ca.reshape(rows_flat, 11, horizon + 1).T
        x0, x_ref, s_ref = hover.targets_expr(state, rows, d_new)
        stacked = ca.vertcat(x0, d_new, ca.vec(x_ref[1:, :].T), ca.vec(s_ref[:-1, :].T))
        return ca.Function(
            "lmpc_prepare",
            [state, rows_flat, x_prev, s_prev, psi_prev, p_prev, d, alpha],
            [stacked],
            ["state", "rows", "x_prev", "s_prev", "psi_prev", "p_prev", "d", "alpha"],
            ["z"],
        )

    def _vector_matrix(self) -> np.ndarray:
        """``[q_u; soft_free] = M @ [x0; d; x_ref; s_ref]``: gradient and free soft rows."""
        n_ref = self._gq.shape[1]
        gq_free = self._gq @ np.hstack([self._phi, self._psi])
        gradient = np.hstack([gq_free, -self._gq, -np.diag(self._r_diag)])
        free = np.hstack([self._phi, self._psi])[self._soft]
        soft = np.hstack([free, np.zeros((len(self._soft), n_ref + len(self._r_diag)))])
        return np.ascontiguousarray(np.vstack([gradient, soft]))

    def solve(self, state: np.ndarray, rows: np.ndarray, *, estimate: bool = False) -> MpcStep:
        """Solve the QP for ``state`` (12,) and reference rows (N + 1, 11).

        With ``estimate`` the disturbance estimate is first updated from the previous
        step. Updates the plan, the warm start and the counters; returns the step.
        """
        previous = self._previous
        alpha = self._alpha if (estimate and previous is not None) else 0.0
        if previous is None:
            previous = (np.zeros(12), np.zeros(self.n_rotors), 0.0, np.zeros(3))
        (z,) = self._vectors(state, rows.ravel(), *previous, self.disturbance, alpha)
        x0, self.disturbance = z[:12].copy(), z[12:18].copy()
        w = self._matrix @ z
        n_u, n_s = self._n_u, self._n_s
        self._q[:n_u] = w[:n_u]
        self._low[:n_s] = -self._soft_limits - w[n_u:]
        self._high[:n_s] = self._soft_limits - w[n_u:]
        info, x = self._solver_step()
        status = info.status_val
        plan = None
        if status in _OK or status in _CAPPED:
            candidate = x[: self._n_u] if x is not None else None
            if candidate is not None and np.all(np.isfinite(candidate)):
                plan = candidate.reshape(self.config.horizon, self.n_rotors).copy()
                if status in _CAPPED:
                    self._limited += 1
        failed = plan is None
        slack = np.zeros((self.config.horizon, 5))
        if failed:
            self._failures += 1
            plan = np.vstack([self._plan[1:], self._plan[-1:]])
        else:
            slack = x[self._n_u :].reshape(self.config.horizon, 5).copy()
        # The QP meets the box to its tolerance; the applied input meets it exactly.
        applied = np.clip(plan[0], self._s_low, self._s_high)
        self._plan = plan
        self._iterations.append(int(info.iter))
        self._previous = (x0.copy(), applied, float(state[8]), state[0:3].copy())
        return MpcStep(
            inputs=plan,
            omega=self.hover.speeds(applied),
            slack=slack,
            x0=x0,
            disturbance=self.disturbance.copy(),
            status=str(info.status),
            iterations=int(info.iter),
            residual=float(info.prim_res),
            failed=failed,
        )

    def prediction(self, step: MpcStep) -> np.ndarray:
        """The linear model's predicted states ``x_1..x_N`` (N, 12) for a step's plan."""
        free = self._phi @ step.x0 + self._psi @ step.disturbance
        return (free + self._gamma @ step.inputs.ravel()).reshape(self.config.horizon, 12)

    def _solver_step(self):
        """Update the vectors and solve; ``(info, x)``.

        Calls the OSQP extension object directly when it is there (the wrapper's
        ``update``/``solve`` add about 50 us of Python per step); the vectors are
        finite, so the wrapper's clipping to ``OSQP_INFTY`` is not needed.
        """
        core = getattr(self._solver, "_solver", None)
        if core is None:  # pragma: no cover - other osqp versions
            self._solver.update(q=self._q, l=self._low, u=self._high)
            result = self._solver.solve(raise_error=False)
            return result.info, result.x
        core.update_data_vec(q=self._q, l=self._low, u=self._high)
        core.solve()
        return core.info, core.solution.x

    def statistics(self) -> MpcStatistics:
        """Solve times, iterations and failures since the last :meth:`reset`."""
        return statistics(self._times, self._iterations, self._failures, self._limited)

    def internals(self) -> dict:
        """:meth:`statistics` and the disturbance estimate, as a flat dict."""
        out = self.statistics().to_dict()
        for name, value in zip(("du", "dv", "dw", "dp", "dq", "dr"), self.disturbance, strict=True):
            out[f"disturbance_{name}"] = float(value)
        return out

    def __repr__(self) -> str:
        c = self.config
        return f"LinearMpc({self.model.vehicle.name!r}, N={c.horizon}, {c.rate:g} Hz)"
