"""Nonlinear MPC on the full model: multiple shooting, real-time iteration or ipopt.

The prediction model is one RK4 step (:func:`explicit_rk_step`) of
:attr:`Model.dynamics` per control step, with the inputs written as relative
speed-squared deviations ``s`` (as in :class:`LinearMpc`) and a constant
acceleration disturbance ``d`` on the velocity and rate rows, estimated online
from the one-step prediction error (offset-free, as for the linear MPC).

Decision variables ``w = (x_0..x_N, s_0..s_{N-1}, sigma)``, positions relative to
the vehicle, yaw and references unwrapped near the current yaw. The cost is a
least-squares residual ``r(w)``: the state error ``e_k`` in the reference's heading
frame (position, inertial velocity, attitude, rates) weighted by ``Q`` and, at the
end, by the Riccati matrix of the hover linearisation; input errors weighted by
``R``; soft-limit slacks by ``rho``. Constraints: ``x_0`` equals the measurement,
``x_{k+1} = F(x_k, s_k, d)``, box limits on ``s``, and the soft tilt and speed limits.

``solver="rti"``: one Gauss-Newton SQP step per control step (the real-time
iteration), a sparse QP in ``dw`` with the structure fixed at set-up; each step
only replaces the values of the matrices and vectors (OSQP ``update``).
``solver="ipopt"``: the same NLP solved to convergence, for reference.
"""

from __future__ import annotations

import math
import time

import casadi as ca
import numpy as np
import osqp
import scipy.sparse as sp

from ._frames import rot_z, rotation_inertial_from_body
from ._integrators import RK4, explicit_rk_step
from ._lmpc import LinearMpc
from ._model import Model
from ._mpc_common import (
    DISTURBANCE_ROWS,
    BufferedFunction,
    MpcConfig,
    MpcStatistics,
    ReferencePreview,
    statistics,
    wrap_expr,
)
from ._rti import ShootingQp
from ._vehicle import Vehicle

__all__ = ["NonlinearMpc"]

_OK = (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
_CAPPED = (osqp.SolverStatus.OSQP_MAX_ITER_REACHED, osqp.SolverStatus.OSQP_TIME_LIMIT_REACHED)


class NonlinearMpc:
    """Nonlinear MPC (multiple shooting, RTI with OSQP or ipopt), a controller for ``fly``.

    Parameters
    ----------
    vehicle_or_model : Vehicle or Model
    config : MpcConfig
        As for :class:`LinearMpc`; the same weights give the same cost near hover.
    reference : Reference, optional
        Trajectory to preview over the horizon.
    solver : {"rti", "ipopt"}
        One SQP step per control step, or ipopt to convergence.
    scaling : int
        OSQP's Ruiz scaling iterations for the RTI QP; 0 (default) because a matrix
        update would redo the scaling every step (about 0.2 ms).
    compiled : bool, optional
        Compile the stage Jacobians to C (cached on disk): ``None`` when a compiler is
        present, ``True`` to require one, ``False`` for CasADi's SX virtual machine.
    qp_rho : float
        OSQP's ADMM penalty for the (unscaled) RTI QP, in place of ``config.rho``.

    Notes
    -----
    Controller protocol as :class:`LinearMpc`: :attr:`rate`, :meth:`reset`,
    ``mpc(t, state, row) -> omega (n,)``, :meth:`statistics`.
    """

    def __init__(
        self,
        vehicle_or_model: Vehicle | Model,
        *,
        config: MpcConfig | None = None,
        reference=None,
        solver: str = "rti",
        scaling: int = 0,
        compiled: bool | None = None,
        qp_rho: float = 0.03,
    ) -> None:
        if solver not in ("rti", "ipopt"):
            raise ValueError(f"solver = {solver!r}: choose 'rti' or 'ipopt'")
        model = vehicle_or_model if isinstance(vehicle_or_model, Model) else Model(vehicle_or_model)
        self.model, self.solver = model, solver
        self.config = config = config or MpcConfig()
        # The linear MPC supplies the hover model, the Riccati terminal weight and the box.
        self.linear = LinearMpc(model, config=config)
        self.hover = self.linear.hover
        self.preview = ReferencePreview(config.horizon, config.dt, reference)
        self.n_rotors = model.n_rotors
        self._s_low, self._s_high = self.hover.input_bounds(config.omega_min)
        self._alpha = (
            0.0
            if config.disturbance_time_constant is None
            else 1.0 - math.exp(-config.dt / config.disturbance_time_constant)
        )
        self._scaling, self._compiled, self._qp_rho = scaling, compiled, qp_rho
        self._build()
        self.reset()

    @property
    def rate(self) -> float:
        """Control rate (Hz)."""
        return self.config.rate

    # ---------------------------------------------------------------- set-up
    def _build(self) -> None:
        cfg, hover, n, horizon = self.config, self.hover, self.n_rotors, self.config.horizon
        sym = ca.SX if self.model.symbol is ca.SX else ca.MX
        x, s, d = sym.sym("x", 12), sym.sym("s", n), sym.sym("d", 6)
        omega = ca.sqrt(hover.omega_hover**2 * (1 + s))
        xdot = self.model.dynamics(x, omega) + ca.DM(hover.inject) @ d
        f = ca.Function("nmpc_f", [x, s, d], [xdot], ["x", "s", "d"], ["xdot"])
        self.step = explicit_rk_step(f, cfg.dt, RK4)
        self._predict = BufferedFunction(self.step)
        e_rows = list(DISTURBANCE_ROWS)
        self._observer = np.linalg.pinv(hover.e[e_rows])

        n_x, n_s, n_soft = 12 * (horizon + 1), n * horizon, 5 * horizon
        w = sym.sym("w", n_x + n_s + n_soft)
        states = ca.reshape(w[:n_x], 12, horizon + 1)
        inputs = ca.reshape(w[n_x : n_x + n_s], n, horizon)
        slack = ca.reshape(w[n_x + n_s :], 5, horizon)
        # Parameters: measured state (relative position), disturbance, state references
        # (12 per step: position, inertial velocity, attitude, rates) and input references.
        x0, dist = sym.sym("x0", 12), sym.sym("d", 6)
        x_ref = sym.sym("x_ref", 12, horizon + 1)
        s_ref = sym.sym("s_ref", n, horizon)
        params = ca.vertcat(x0, dist, ca.vec(x_ref), ca.vec(s_ref))

        q_sqrt = np.sqrt(cfg.weights.state_matrix())
        p_sqrt = np.linalg.cholesky(self.linear.terminal).T
        r_sqrt = math.sqrt(cfg.weights.input)
        residuals, defects, soft = [], [states[:, 0] - x0], []
        for k in range(horizon):
            xk, xn = states[:, k], states[:, k + 1]
            defects.append(xn - self.step(xk, inputs[:, k], dist))
            residuals.append(r_sqrt * (inputs[:, k] - s_ref[:, k]))
            error = _state_error(xn, x_ref[:, k + 1])
            residuals.append(ca.DM(p_sqrt if k == horizon - 1 else q_sqrt) @ error)
            soft.append(_soft_quantities(xn) - slack[:, k])
        residuals.append(math.sqrt(cfg.weights.slack) * ca.vec(slack))
        residual = ca.vertcat(*residuals)
        equality, soft_rows = ca.vertcat(*defects), ca.vertcat(*soft)
        self._sizes = (n_x, n_s, n_soft, equality.numel(), soft_rows.numel())
        self._limits = np.tile(cfg.soft_limits(), horizon)
        self._w_sym, self._p_sym = w, params
        self._residual, self._equality, self._soft_rows = residual, equality, soft_rows
        if self.solver == "ipopt":
            self._build_ipopt()
        else:
            self._build_rti()
        self._references = BufferedFunction(self._reference_function())

    def _build_rti(self) -> None:
        """The structured Gauss-Newton QP (pattern fixed here, values per step)."""
        cfg, horizon = self.config, self.config.horizon
        q_sqrt = np.sqrt(cfg.weights.state_matrix())
        weights = np.array([q_sqrt] * (horizon - 1) + [np.linalg.cholesky(self.linear.terminal).T])
        settings = cfg.osqp_settings(scaling=self._scaling, rho=self._qp_rho)
        self._qp = ShootingQp(
            self.step,
            _state_error,
            _soft_quantities,
            weights,
            cfg.weights.input,
            cfg.weights.slack,
            (self._s_low, self._s_high),
            cfg.soft_limits(),
            settings,
            compiled=self._compiled,
        )

    def _build_ipopt(self) -> None:
        nlp = {
            "x": self._w_sym,
            "p": self._p_sym,
            "f": 0.5 * ca.sumsqr(self._residual),
            "g": ca.vertcat(self._equality, self._soft_rows),
        }
        options = {"ipopt.print_level": 0, "print_time": False, "ipopt.tol": 1e-10}
        self._nlp = ca.nlpsol("nmpc_ipopt", "ipopt", nlp, options)

    def _reference_function(self) -> ca.Function:
        """``(state, rows, d) -> (x0, x_ref, s_ref)`` with positions relative to the vehicle."""
        horizon, hover = self.config.horizon, self.hover
        state, d = ca.SX.sym("state", 12), ca.SX.sym("d", 6)
        flat = ca.SX.sym("rows", 11 * (horizon + 1))
        rows = ca.reshape(flat, 11, horizon + 1).T
        psi = state[8]
        yaw = [psi + wrap_expr(rows[0, 9] - psi)]
        for k in range(1, horizon + 1):
            yaw.append(yaw[-1] + wrap_expr(rows[k, 9] - rows[k - 1, 9]))
        velocity, accel = [], []
        for k in range(horizon + 1):
            rot = rot_z(yaw[k])
            velocity.append((rot @ rows[k, 3:6].T).T)
            accel.append((rot @ rows[k, 6:9].T).T)
        attitude, rates, inputs = hover.feedforward_expr(
            ca.vertcat(*velocity), ca.vertcat(*accel), d
        )
        position = rows[:, 0:3] - ca.repmat(state[0:3].T, horizon + 1, 1)
        x_ref = ca.horzcat(position, rows[:, 3:6], attitude, ca.vertcat(*yaw), rates, rows[:, 10])
        x0 = ca.vertcat(ca.DM.zeros(3, 1), state[3:12])
        return ca.Function(
            "nmpc_references",
            [state, flat, d],
            [x0, ca.vec(x_ref.T), ca.vec(inputs[:-1, :].T)],
            ["state", "rows", "d"],
            ["x0", "x_ref", "s_ref"],
        )

    # --------------------------------------------------------------- running
    def set_reference(self, reference) -> None:
        """Preview ``reference`` (``sample(time)``) over the horizon from now on."""
        self.preview = ReferencePreview(self.config.horizon, self.config.dt, reference)

    def reset(self, model: Model | None = None, x0: np.ndarray | None = None) -> None:
        """Forget the plan, the disturbance estimate and the statistics."""
        if model is not None and model.n_rotors != self.n_rotors:
            raise ValueError(
                f"the MPC was built for {self.n_rotors} rotors, the plant has {model.n_rotors}"
            )
        self.disturbance = np.zeros(6)
        self._guess: np.ndarray | None = None
        self._previous: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._times: list[float] = []
        self._iterations: list[int] = []
        self._failures = 0
        self._limited = 0

    def __call__(self, t: float, state: np.ndarray, reference_row: np.ndarray) -> np.ndarray:
        """Rotor speed command (n,) rad/s for the measured ``state`` (12,) at time ``t``."""
        start = time.perf_counter()
        state = np.asarray(state, dtype=float)[:12]
        rows = self.preview.rows(t, np.asarray(reference_row, dtype=float))
        self._estimate(state)
        omega = self.solve(state, rows)
        self._times.append(time.perf_counter() - start)
        return omega

    def _estimate(self, state: np.ndarray) -> None:
        """Update the disturbance from the last one-step prediction error (velocity, rates)."""
        if self._previous is None or self._alpha == 0.0:
            return
        x_prev, s_prev, _ = self._previous
        predicted = self._predict(x_prev, s_prev, self.disturbance)[0]
        rows = list(DISTURBANCE_ROWS)
        self.disturbance = self.disturbance + self._alpha * (
            self._observer @ (state[rows] - predicted[rows])
        )

    def parameters(self, state: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """The NLP parameter vector for ``state`` (12,) and reference rows (N + 1, 11)."""
        x0, x_ref, s_ref = self._references(state, rows.ravel(), self.disturbance)
        return np.concatenate([x0, self.disturbance, x_ref, s_ref])

    def solve(self, state: np.ndarray, rows: np.ndarray, *, iterations: int = 1) -> np.ndarray:
        """One control step (``iterations`` SQP steps for RTI); the rotor speeds (n,) rad/s."""
        params = self.parameters(state, rows)
        guess = self._shifted_guess(state, params)
        if self.solver == "ipopt":
            w, ok, count = self._solve_ipopt(guess, params)
        else:
            w, ok, count = guess, True, 0
            for _ in range(iterations):
                w, ok_i, used = self._sqp_step(w, params)
                ok, count = ok and ok_i, count + used
        if not ok:
            self._failures += 1
        self._iterations.append(count)
        self._guess = w
        n_x = self._sizes[0]
        s0 = np.clip(w[n_x : n_x + self.n_rotors], self._s_low, self._s_high)
        self._previous = (params[:12].copy(), s0, state[0:3].copy())
        return self.hover.speeds(s0)

    def _shifted_guess(self, state: np.ndarray, params: np.ndarray) -> np.ndarray:
        """The previous solution one step on, about the new position; ``x_0`` measured."""
        horizon, n = self.config.horizon, self.n_rotors
        n_x, n_s, n_soft, _, _ = self._sizes
        x0 = params[:12]
        if self._guess is None:
            return np.concatenate([np.tile(x0, horizon + 1), np.zeros(n_s + n_soft)])
        w = self._guess
        states = w[:n_x].reshape(horizon + 1, 12).copy()
        states[:, 0:3] -= state[0:3] - self._previous[2]
        # Keep the guessed yaw continuous with the measured one.
        states[:, 8] -= 2 * np.pi * np.round((states[1, 8] - x0[8]) / (2 * np.pi))
        states = np.vstack([states[1:], states[-1:]])
        inputs = w[n_x : n_x + n_s].reshape(horizon, n)
        slack = w[n_x + n_s :].reshape(horizon, 5)
        return np.concatenate(
            [
                states.ravel(),
                np.vstack([inputs[1:], inputs[-1:]]).ravel(),
                np.vstack([slack[1:], slack[-1:]]).ravel(),
            ]
        )

    def _sqp_step(self, w: np.ndarray, params: np.ndarray):
        """One Gauss-Newton SQP step from ``w``: ``(w + dw, solved, QP iterations)``."""
        horizon, n = self.config.horizon, self.n_rotors
        x_ref = params[18 : 18 + 12 * (horizon + 1)].reshape(horizon + 1, 12)
        s_ref = params[18 + 12 * (horizon + 1) :].reshape(horizon, n)
        w_new, ok, capped, iterations = self._qp.step(
            w, params[:12], x_ref[1:], s_ref, params[12:18]
        )
        if capped:
            self._limited += 1
        return w_new, ok, iterations

    def _solve_ipopt(self, guess: np.ndarray, params: np.ndarray):
        n_x, n_s, _, n_eq, _ = self._sizes
        horizon = self.config.horizon
        low, high = np.full(guess.size, -np.inf), np.full(guess.size, np.inf)
        low[n_x : n_x + n_s] = np.tile(self._s_low, horizon)
        high[n_x : n_x + n_s] = np.tile(self._s_high, horizon)
        g_low = np.concatenate([np.zeros(n_eq), -self._limits])
        g_high = np.concatenate([np.zeros(n_eq), self._limits])
        result = self._nlp(x0=guess, p=params, lbx=low, ubx=high, lbg=g_low, ubg=g_high)
        stats = self._nlp.stats()
        ok = bool(stats["success"])
        w = np.asarray(result["x"], dtype=float).ravel()
        return (w if ok else guess), ok, int(stats.get("iter_count", 0))

    def plan(self) -> tuple[np.ndarray, np.ndarray]:
        """The last solution: states (N + 1, 12), positions relative to the vehicle at the
        solve, and inputs (N, n) as relative speed-squared deviations."""
        if self._guess is None:
            raise ValueError("no plan yet: call the controller or solve() first")
        n_x, n_s = self._sizes[0], self._sizes[1]
        states = self._guess[:n_x].reshape(self.config.horizon + 1, 12)
        return states, self._guess[n_x : n_x + n_s].reshape(self.config.horizon, self.n_rotors)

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
        return (
            f"NonlinearMpc({self.model.vehicle.name!r}, N={c.horizon}, {c.rate:g} Hz, "
            f"{self.solver})"
        )


def _state_error(x, ref):
    """State error in the reference's heading frame (12,): position, inertial velocity,
    attitude, rates. ``ref`` = (position, NED velocity, roll, pitch, yaw, rates)."""
    rot = rot_z(ref[8])
    velocity = rotation_inertial_from_body(x[6], x[7], x[8]) @ x[3:6]
    return ca.vertcat(rot @ (x[0:3] - ref[0:3]), rot @ (velocity - ref[3:6]), x[6:12] - ref[6:12])


def _soft_quantities(x):
    """Roll, pitch and the inertial velocity in the heading frame (5,): the soft-limited
    quantities (as in :class:`LinearMpc`)."""
    return ca.vertcat(x[6], x[7], rotation_inertial_from_body(x[6], x[7], 0) @ x[3:6])


def _csc(sparsity: ca.Sparsity, values: np.ndarray) -> sp.csc_matrix:
    """A scipy CSC matrix with CasADi's pattern (explicit zeros kept)."""
    shape = (sparsity.size1(), sparsity.size2())
    return sp.csc_matrix(
        (np.asarray(values, dtype=float), sparsity.row(), sparsity.colind()), shape=shape
    )
