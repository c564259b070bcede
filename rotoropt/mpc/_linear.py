r"""Linear MPC on the hover linearisation (or, as an option, along its previous plan).

Formulation (heading coordinates, see :mod:`rotoropt.mpc._config`): the state is
the 12-vector relative to the vehicle's own position and yaw, extended (with
``actuator_lag``, the default) by the rotor states ``s``, the relative rotor
speed-squared deviations, which follow the commands ``s_c`` (the inputs) through
``fly``'s closed speed loop, a first-order lag (:mod:`rotoropt.mpc._actuator`).
Thrust and moments are linear in ``s``. With ``x_{k+1} = A x_k + B s_c,k + E d``
(``d`` a constant acceleration disturbance, estimated online) the states are
eliminated (condensing): ``X = Phi x_0 + Gamma S + Psi d``, so the QP has only the
``n N`` commands and one slack per soft state limit and step as variables:

.. math::

    \min_{S, \sigma \ge 0} \sum_{k=1}^{N} \|x_k - r_k\|^2_{Q_k}
        + \sum_{k=0}^{N-1} \|s_{c,k} - s^{ref}_k\|^2_R
        + \tfrac{\rho_2}{2} \|\sigma\|^2 + \rho_1 \mathbf{1}^T\sigma
    \quad \text{s.t.} \quad s_{min} \le s_{c,k} \le s_{max},
    \quad |c_j x_k| \le \bar c_j (1 + \sigma_k),
    \quad v_{min} \le a_c s_{c,k} + a_s s_k \le v_{max}

with ``Q_N`` the discrete Riccati solution (so the unconstrained MPC is the LQR of
the same model), soft limits on roll, pitch and the speeds relative to their
limits, one slack ``sigma_k`` per step (an exact L1 penalty ``rho_1`` plus the
quadratic ``rho_2``), and the speed loop's linearised voltage
kept in its range (hard rows, always feasible). The Hessian and the constraint
matrix are built once (:mod:`rotoropt.mpc._qp`); each step computes the references
with one (compiled) CasADi call. The QP's unconstrained answer (one product) is its
exact answer when it meets every row (:mod:`rotoropt.mpc._unconstrained`); otherwise
OSQP gets the vectors (two more products), updates ``q``, ``l`` and ``u`` and
warm-starts from the previous answer shifted by one step. ``linearisation="plan"``
re-linearises along the shifted previous plan every step (:mod:`rotoropt.mpc._ltv`).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import casadi as ca
import numpy as np
import scipy.linalg

from rotoropt._util.codegen import compiled_or_vm
from rotoropt._util.fast_call import BufferedFunction
from rotoropt._util.threads import one_blas_thread
from rotoropt.model._model import Model
from rotoropt.model._resolve import as_model
from rotoropt.mpc._condense import condense
from rotoropt.mpc._config import (
    DISTURBANCE_ROWS,
    HoverModel,
    MpcConfig,
    MpcStatistics,
    ReferencePreview,
    heading_state,
    statistics,
)
from rotoropt.mpc._health import health_plan
from rotoropt.mpc._ltv import LINEARISATIONS, PlanProblem, heading_step
from rotoropt.mpc._qp import CondensedQp, QpAnswer
from rotoropt.mpc._records import MpcStep
from rotoropt.mpc._records import internals as mpc_internals
from rotoropt.mpc._unconstrained import RowCheck, check_rows
from rotoropt.physics._frames import rot_z, rotation_inertial_from_body, wrap_angle
from rotoropt.physics._rigid_body import N_BODY_STATES, RATES, VELOCITY
from rotoropt.vehicle._parts import Vehicle

__all__ = ["LinearMpc", "MpcStep", "SOLVERS"]

SOLVERS = ("auto", "osqp")
"""How :class:`LinearMpc` solves its QP: ``"auto"`` the unconstrained answer when it meets
every row (exact; :mod:`rotoropt.mpc._unconstrained`), else OSQP; ``"osqp"`` OSQP always."""

# OSQP adapts rho (a refactorisation, about 0.2 ms) only within a solve that has run this
# many iterations: smooth steps (5 iterations from the shifted warm start) keep the
# factorisation; hard ones (2 m steps at the tilt limit, often capped) converge faster.
_RHO_INTERVAL = 50
# Termination checked after every ADMM iteration, not every fifth: from the shifted warm
# start one iteration already meets the tolerance on smooth references (Crazyflie circle:
# 1 iteration, 0.15 ms median, against 5 iterations and 0.26 ms checking every fifth, in
# the same run; RMSE 0.49 against 0.38 mm, 2 m steps alike: 35.5 deg peak tilt, 1.42 s).
_CHECK_TERMINATION = 1


class LinearMpc:
    """Linear MPC, a controller for ``rotoropt.fly``: hover (or plan) linearisation,
    the condensed QP solved exactly without constraints when no row is active, else OSQP.

    Parameters
    ----------
    vehicle_or_model : Vehicle, Model, preset name or vehicle-file path
        The controller's model of the vehicle.
    config : MpcConfig
        Horizon, rate, weights, soft limits, actuator model, solver caps.
    reference : Reference, optional
        Trajectory to preview over the horizon (``sample(time)``); without it the
        current reference row is extrapolated with its velocity and acceleration.
    compiled : bool, optional
        Compile the per-step reference Function to C (cached on disk; about 6 us less
        per step): ``None`` when a compiler is present, ``True`` to require one,
        ``False`` for CasADi's SX virtual machine.
    linearisation : {"hover", "plan"}
        ``"hover"`` (default): one linearisation at hover, the QP's matrices fixed.
        ``"plan"``: linear time-varying, re-linearised every step along the previous plan
        shifted by one step with the model's CasADi Jacobians (:mod:`rotoropt.mpc._ltv`);
        markedly better far from hover (fast circle), several times slower per step.
    solver : {"auto", "osqp"}
        ``"auto"`` (default): the unconstrained minimiser when it meets every row (then
        it is the QP's exact answer), OSQP when a row would be violated. ``"osqp"``:
        OSQP every step (to its tolerance).

    Notes
    -----
    Controller protocol: :attr:`rate` (Hz), :meth:`reset` and ``mpc(t, state, row)``
    returning the rotor speed command (n,) rad/s. ``state`` is the 12-state, or the
    ``12 + n`` state of ``fly`` with motor dynamics, whose rotor speeds are then the
    initial rotor states (with 12 entries the previous command is used, exact for
    ideal actuators). :meth:`statistics` reports solve times, failures (steps that
    fell back to the shifted previous plan), steps capped by the iteration budget and,
    in the opt-in real-time mode (``MpcConfig.real_time``), by the wall clock.
    """

    @one_blas_thread()
    def __init__(
        self,
        vehicle_or_model: Vehicle | Model | str | Path,
        *,
        config: MpcConfig | None = None,
        reference=None,
        compiled: bool | None = None,
        linearisation: str = "hover",
        solver: str = "auto",
    ) -> None:
        if linearisation not in LINEARISATIONS:
            raise ValueError(
                f"linearisation = {linearisation!r}: must be one of {', '.join(LINEARISATIONS)}"
            )
        if solver not in SOLVERS:
            raise ValueError(f"solver = {solver!r}: must be one of {', '.join(SOLVERS)}")
        self.linearisation, self.solver = linearisation, solver
        model = as_model(vehicle_or_model, name="vehicle_or_model")
        self.model = model
        self.config = config = config or MpcConfig()
        self.hover = hover = HoverModel(
            model, config.dt, lag=config.actuator_lag, speed_loop_gain=config.speed_loop_gain
        )
        self.preview = ReferencePreview(config.horizon, config.dt, reference)
        n = model.n_rotors
        self.n_rotors, self.n_states = n, hover.n_states
        q = scipy.linalg.block_diag(
            config.weights.state_matrix(), np.zeros((hover.n_states - N_BODY_STATES,) * 2)
        )
        r = config.weights.input * np.eye(n)
        self.terminal = scipy.linalg.solve_discrete_are(hover.a, hover.b, q, r)
        self.lqr_gain = np.linalg.solve(
            r + hover.b.T @ self.terminal @ hover.b, hover.b.T @ self.terminal @ hover.a
        )
        self._s_low, self._s_high = hover.input_bounds(config.omega_min)
        if np.any(self._s_low > 0) or np.any(self._s_high < 0):
            raise ValueError(
                f"{model.vehicle.name}: hover rotor speeds {hover.omega_hover} lie outside "
                f"[omega_min, omega_max] = [{config.omega_min}, {model.omega_max}] rad/s"
            )
        self._q_stage, self._r_stage = q, r
        self._build(q, r)
        self._qp = self._setup_solver(self._hessian)
        self._n_u, self._n_c, self._n_s, self._n_v = self._qp.sizes
        self._alpha = (
            0.0
            if config.disturbance_time_constant is None
            else 1.0 - math.exp(-config.dt / config.disturbance_time_constant)
        )
        self._gradient, self._free = self._vector_matrices(self._gq)
        # The entries of z the gradient uses (the stage weight on the rotor states is zero,
        # so their references before the last step drop out): the row check's input.
        self._used = np.flatnonzero(np.any(self._gradient != 0, axis=0))
        vectors, self.compiled = compiled_or_vm(self._vector_function(), compiled)
        self._vectors = BufferedFunction(vectors)
        # (QP, gradient matrix, row check) with and without the yaw error in the cost (see
        # set_rotor_health); the yaw-free triple is built the first time it is needed.
        self._variants = {True: (self._qp, self._gradient, self._row_check(self._hessian))}
        self._plan_problem = None
        if linearisation == "plan":
            self._plan_problem = PlanProblem(
                hover,
                config.horizon,
                config.soft_matrix(hover.n_states) / self._soft_limits[:, None],
                {True: (q, self.terminal), False: self._yaw_free_weights()},
                config.weights.input,
                hover.lag.voltage_rows()[:2] if hover.lag is not None else None,
                compiled,
            )
        self.reset()

    def set_rotor_health(self, health: np.ndarray) -> None:
        """Rotor health (n,), 1 healthy, 0 failed (``fly`` calls this when it changes).

        A failed rotor's input is pinned at the bottom of its box, its voltage rows are
        released and the references are solved over the healthy rotors
        (:mod:`rotoropt.mpc._health`). Where yaw authority is gone the yaw error leaves
        the cost: a second QP, set up once (a few ms) the first time it is needed.
        """
        self.health = health_plan(self.hover, health, (self._s_low, self._s_high))
        yaw = self.health.yaw_authority
        if yaw not in self._variants:
            self._variants[yaw] = self._yaw_free_variant()
        qp, gradient, check = self._variants[yaw]
        if qp is not self._qp:
            qp.reset()
            self._qp, self._gradient = qp, gradient
        self._check = check if self.solver == "auto" else None
        self._qp.set_box(self.health.low, self.health.high, self.health.failed)
        self._row_bounds = self._bounds(self.health)
        check.set_bounds(*self._row_bounds)
        self._vectors.args[-3][:] = self.health.feedforward.ravel(order="F")
        self._vectors.args[-2][:] = self.health.offset
        self._vectors.args[-1][:] = self.health.pinned

    @property
    def rate(self) -> float:
        """Control rate (Hz)."""
        return self.config.rate

    def _build(self, q: np.ndarray, r: np.ndarray) -> None:
        hover, horizon, n, nx = self.hover, self.config.horizon, self.n_rotors, self.n_states
        phi, gamma, psi = condense(hover.a, hover.b, hover.e, horizon)
        self._phi, self._gamma, self._psi = phi, gamma, psi
        self._gq, self._hessian = self._weighted(q, self.terminal, r)
        self._r_diag = np.tile(np.diag(r), horizon)
        self._soft = np.kron(np.eye(horizon), self.config.soft_matrix(nx))
        # Soft rows relative to their limits, |c_j x_k| / limit_j <= 1 + sigma_k, with
        # one slack per step for its seven rows.
        self._soft_limits = self.config.soft_limits()
        self._soft_scale = 1.0 / np.tile(self._soft_limits, horizon)
        # Voltage rows a_c s_c,k + a_s s_k, k = 0..N-1: s_0 is measured, s_k (k >= 1) the
        # rotor rows of the predicted state x_k (rows of x_1..x_{N-1} in Phi, Gamma, Psi).
        if hover.lag is not None:
            a_c, a_s, low, high = hover.lag.voltage_rows()
            rotor = np.array(
                [nx * (k - 1) + N_BODY_STATES + i for k in range(1, horizon) for i in range(n)]
            )
            lagged = np.vstack([np.zeros((n, n * horizon)), gamma[rotor]])
            self._volt_matrix = (
                np.kron(np.eye(horizon), np.diag(a_c)) + np.tile(a_s, horizon)[:, None] * lagged
            )
            self._volt_rotor, self._volt_gain = rotor, np.tile(a_s, horizon)
            self._volt_bounds = (np.tile(low, horizon), np.tile(high, horizon))
        else:
            self._volt_matrix = np.zeros((0, n * horizon))

    def _weighted(self, q: np.ndarray, terminal: np.ndarray, r: np.ndarray):
        """``(Gamma^T Q_bar, Hessian)`` of the condensed cost for stage weight ``q`` and
        ``terminal`` (nx, nx), input weight ``r`` (n, n)."""
        horizon = self.config.horizon
        q_bar = scipy.linalg.block_diag(*([q] * (horizon - 1) + [terminal]))
        gq = self._gamma.T @ q_bar
        return gq, gq @ self._gamma + np.kron(np.eye(horizon), r)

    def _yaw_free_weights(self) -> tuple[np.ndarray, np.ndarray]:
        """Stage and terminal weights with the yaw error out of the cost."""
        q, terminal = self._q_stage.copy(), self.terminal.copy()
        q[8, :] = q[:, 8] = terminal[8, :] = terminal[:, 8] = 0.0
        return q, terminal

    def _yaw_free_variant(self) -> tuple[CondensedQp, np.ndarray, RowCheck]:
        """The QP, gradient matrix and row check with the yaw error out of the cost (stage
        and terminal weights' yaw row and column zero)."""
        gq, hessian = self._weighted(*self._yaw_free_weights(), self._r_stage)
        gradient = self._vector_matrices(gq)[0]
        return self._setup_solver(hessian), gradient, self._row_check(hessian, gradient)

    def _row_check(self, hessian: np.ndarray, gradient: np.ndarray | None = None) -> RowCheck:
        """The unconstrained answer and its row check for the hover QP (``z`` -> plan)."""
        gradient = self._gradient if gradient is None else gradient
        rows = np.vstack(
            [self._soft_scale[:, None] * (self._soft @ self._gamma), self._volt_matrix]
        )
        if np.any(np.delete(gradient, self._used, axis=1)):
            raise RuntimeError(
                "internal: the yaw-free gradient uses an entry the healthy one does not"
            )
        return RowCheck(hessian, gradient[:, self._used], rows, self._free)

    def _bounds(self, health) -> tuple[np.ndarray, ...]:
        """``(box low, box high, row low, row high)`` of the plan and the rows for a
        health plan: soft rows +-1 (relative), voltage rows released for failed rotors."""
        horizon, n_c = self.config.horizon, len(self._soft)
        row_low, row_high = [-np.ones(n_c)], [np.ones(n_c)]
        if self.hover.lag is not None:
            free = np.tile(health.failed, horizon)
            row_low.append(np.where(free, -np.inf, self._volt_bounds[0]))
            row_high.append(np.where(free, np.inf, self._volt_bounds[1]))
        box = (np.tile(health.low, horizon), np.tile(health.high, horizon))
        return (*box, np.concatenate(row_low), np.concatenate(row_high))

    def _setup_solver(self, hessian: np.ndarray, soft=None, volt=None) -> CondensedQp:
        cfg, horizon = self.config, self.config.horizon
        volt_bounds = self._volt_bounds if self.hover.lag is not None else None
        return CondensedQp(
            hessian,
            self._soft_scale[:, None] * (self._soft @ self._gamma) if soft is None else soft,
            self._volt_matrix if volt is None else volt,
            horizon=horizon,
            rows_per_step=len(self._soft) // horizon,
            box=(self._s_low, self._s_high),
            volt_bounds=volt_bounds,
            slack=cfg.weights.slack,
            slack_linear=cfg.weights.slack_linear,
            settings=cfg.osqp_settings(check_termination=_CHECK_TERMINATION),
            rho_interval=_RHO_INTERVAL,
        )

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
        self._applied = np.zeros(self.n_rotors)
        self._previous: tuple[np.ndarray, np.ndarray, float, np.ndarray] | None = None
        self._times: list[float] = []
        self._iterations: list[int] = []
        self._failures = 0
        self._limited = 0
        self._time_limited = 0
        self.last_step: MpcStep | None = None
        self._osqp_warm = True
        self._no_slack = np.zeros(self.config.horizon)
        self._ltv_last: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._qp.reset()
        self.set_rotor_health(np.ones(self.n_rotors))

    def __call__(self, t: float, state: np.ndarray, reference_row: np.ndarray) -> np.ndarray:
        """Rotor speed command (n,) rad/s for the measured ``state`` (12,) or (12 + n,)."""
        start = time.perf_counter()
        rows = self.preview.rows(t, np.asarray(reference_row, dtype=float))
        step = self.solve(np.asarray(state, dtype=float), rows, estimate=True)
        self._times.append(time.perf_counter() - start)
        self.last_step = step
        return step.omega

    def rotor_states(self, state: np.ndarray, *, previous: np.ndarray | None = None):
        """Initial rotor states ``s`` (n,): from the rotor speeds of a (12 + n,) ``state``,
        else the previous command (``previous``, this MPC's by default); in the box."""
        if len(state) >= N_BODY_STATES + self.n_rotors:
            s = (
                state[N_BODY_STATES : N_BODY_STATES + self.n_rotors] / self.hover.omega_hover
            ) ** 2 - 1.0
        else:
            s = self._applied if previous is None else previous
        # minimum/maximum: the same as np.clip at a third of its call overhead per step.
        return np.minimum(np.maximum(s, self.health.low), self.health.high)

    def _vector_function(self) -> ca.Function:
        """``(state, s_meas, rows, x_prev, s_prev, psi_prev, p_prev, d, alpha, feedforward,
        offset, pinned) -> z``.

        One call per step (the last three inputs, the rotor health, are set when it
        changes): the disturbance update from the last one-step prediction error and the
        references in heading coordinates, stacked as
        ``z = [x0, d, x_ref[1..N], s_ref[0..N-1]]`` (rotor states and their references
        included with ``actuator_lag``).
        """
        hover, horizon, n, nx = self.hover, self.config.horizon, self.n_rotors, self.n_states
        sym = ca.SX
        state, s_meas = sym.sym("state", N_BODY_STATES), sym.sym("s_meas", n)
        rows_flat = sym.sym("rows", 11 * (horizon + 1))
        x_prev, s_prev = sym.sym("x_prev", nx), sym.sym("s_prev", n)
        psi_prev, p_prev = sym.sym("psi_prev"), sym.sym("p_prev", 3)
        d, alpha = sym.sym("d", 6), sym.sym("alpha")
        # Rotor health (a HealthPlan's arrays), set when it changes, not every step.
        health = (sym.sym("feedforward", 2 + n, 6), sym.sym("offset", 6), sym.sym("pinned", n))
        rotors = [s_meas] if nx > N_BODY_STATES else []
        # Disturbance estimate: the measured state in the previous step's heading
        # coordinates against the linear model's one-step prediction.
        now = heading_state(state)
        measured = ca.vertcat(
            rot_z(psi_prev)[:2, :2] @ (state[0:2] - p_prev[0:2]),
            state[2] - p_prev[2],
            now[3:8],
            wrap_angle(state[8] - psi_prev),
            now[RATES],
            *rotors,
        )
        if self.linearisation == "plan":  # the model's own step, as the plan predicts
            predicted = heading_step(self.model, hover, self.config.dt)(x_prev, s_prev, d)
        else:
            predicted = ca.DM(hover.a) @ x_prev + ca.DM(hover.b) @ s_prev + ca.DM(hover.e) @ d
        rows_idx = list(DISTURBANCE_ROWS)
        innovation = (measured - predicted)[rows_idx]
        if self.linearisation == "plan":
            # d acts on the body axes (Model.dynamics' velocity rows), the state's velocity
            # is inertial in the heading frame: compare the body velocities. At hover the
            # two agree; at 31 deg of tilt the heading-frame innovation put the estimate on
            # the wrong axes and left 0.17 m/s^2 of it on the fast circle.
            body = rotation_inertial_from_body(predicted[6], predicted[7], predicted[8]).T
            innovation[0:3] = state[VELOCITY] - body @ predicted[3:6]
        d_new = d + alpha * ca.DM(np.linalg.pinv(hover.e[rows_idx])) @ innovation
        rows = ca.reshape(rows_flat, 11, horizon + 1).T
        x0, x_ref, s_ref = hover.targets_expr(state, rows, d_new, health)
        if nx > N_BODY_STATES:
            x0, x_ref = ca.vertcat(x0, s_meas), ca.horzcat(x_ref, s_ref)
        stacked = ca.vertcat(x0, d_new, ca.vec(x_ref[1:, :].T), ca.vec(s_ref[:-1, :].T))
        names = ["state", "s_meas", "rows", "x_prev", "s_prev", "psi_prev", "p_prev", "d", "alpha"]
        names += ["feedforward", "offset", "pinned"]
        inputs = [state, s_meas, rows_flat, x_prev, s_prev, psi_prev, p_prev, d, alpha, *health]
        used = stacked[[int(i) for i in self._used]]
        return ca.Function("lmpc_prepare", inputs, [stacked, used], names, ["z", "z_used"])

    def _vector_matrices(self, gq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``q_u = G @ z`` and ``[soft_free; volt_free] = F @ z[:nx + 6]`` for ``z = [x0; d;
        x_ref; s_ref]``: the gradient, and the parts of the constraint rows that do not
        depend on the inputs (only on ``x0`` and ``d``)."""
        free = np.hstack([self._phi, self._psi])
        gradient = np.hstack([gq @ free, -gq, -np.diag(self._r_diag)])
        blocks = [self._soft_scale[:, None] * (self._soft @ free)]
        if self._n_v:
            n, nx = self.n_rotors, self.n_states
            lagged = np.vstack([np.eye(n, nx + 6, N_BODY_STATES), free[self._volt_rotor]])
            blocks.append(self._volt_gain[:, None] * lagged)
        return np.ascontiguousarray(gradient), np.ascontiguousarray(np.vstack(blocks))

    def solve(self, state: np.ndarray, rows: np.ndarray, *, estimate: bool = False) -> MpcStep:
        """Solve the QP for ``state`` ((12,) or (12 + n,)) and reference rows (N + 1, 11).

        With ``estimate`` the disturbance estimate is first updated from the previous
        step. Updates the plan, the warm start and the counters; returns the step.
        """
        state = np.asarray(state, dtype=float)
        s_meas = self.rotor_states(state)
        previous = self._previous
        alpha = self._alpha if (estimate and previous is not None) else 0.0
        if previous is None:
            previous = (np.zeros(self.n_states), np.zeros(self.n_rotors), 0.0, np.zeros(3))
        z, self._z_used = self._vectors(
            state[:N_BODY_STATES], s_meas, rows.ravel(), *previous, self.disturbance, alpha
        )
        nx = self.n_states
        x0, disturbance = z[:nx].copy(), z[nx : nx + 6].copy()
        answer = self._solve_qp(z) if self._plan_problem is None else self._solve_plan(z)
        plan = answer.plan
        self._limited += answer.capped
        self._time_limited += answer.time_limited
        # NaN and inf propagate through the sum: one reduction instead of isfinite + all.
        failed = plan is None or not math.isfinite(float(disturbance.sum()))
        slack = np.zeros((self.config.horizon, 7))
        if failed:
            self._failures += 1
            plan = np.vstack([self._plan[1:], self._plan[-1:]])
        else:
            self.disturbance = disturbance
            if answer.sigma is not self._no_slack:  # the unconstrained route: zero
                # The allowance sigma_k limit_j of each soft row (sigma_k is relative).
                slack = answer.sigma[:, None] * self._soft_limits[None, :]
        # The QP meets the box to its tolerance; the applied input meets it exactly.
        applied = np.minimum(np.maximum(plan[0], self.health.low), self.health.high)
        self._plan, self._applied = plan, applied
        self._iterations.append(answer.iterations)
        if not failed:
            self._previous = (x0.copy(), applied, float(state[8]), state[0:3].copy())
        return MpcStep(
            inputs=plan,
            omega=self.hover.speeds(applied),
            slack=slack,
            x0=x0,
            disturbance=self.disturbance.copy(),
            status=answer.status,
            iterations=answer.iterations,
            residual=answer.residual,
            failed=failed,
        )

    def _solve_qp(self, z: np.ndarray) -> QpAnswer:
        """The hover QP: the unconstrained answer if it meets every row, else OSQP."""
        if self._check is not None:
            flat = self._check.solve(self._z_used, z[: self.n_states + 6])
            if flat is not None:
                self._osqp_warm = False
                return self._unconstrained(flat)
        if not self._osqp_warm:  # the last answer was not OSQP's: start it from that one
            self._qp.seed(self._plan)
            self._osqp_warm = True
        free = self._free @ z[: self.n_states + 6]
        n_c = self._n_c
        return self._qp.solve(self._gradient @ z, free[:n_c], free[n_c:])

    def _solve_plan(self, z: np.ndarray) -> QpAnswer:
        """The QP linearised along the shifted previous plan (``linearisation="plan"``)."""
        horizon, n, nx = self.config.horizon, self.n_rotors, self.n_states
        x0, d = z[:nx], z[nx : nx + 6]
        x_ref, s_ref = z[nx + 6 : nx + 6 + horizon * nx], z[nx + 6 + horizon * nx :]
        if self._previous is None:  # no plan yet: linearise along the input references
            u_bar = s_ref.reshape(horizon, n)
        else:
            u_bar = np.vstack([self._plan[1:], self._plan[-1:]])
        u_bar = np.minimum(np.maximum(u_bar, self.health.low), self.health.high)
        yaw = self.health.yaw_authority
        hessian, gradient, rows, free, x_bar, gamma = self._plan_problem.build(
            x0, d, x_ref, s_ref, u_bar, yaw
        )
        self._ltv_last = (x_bar, gamma.reshape(horizon * nx, horizon * n), u_bar.ravel())
        if self.solver == "auto":
            flat = -scipy.linalg.cho_solve(scipy.linalg.cho_factor(hessian), gradient)
            box_low, box_high, row_low, row_high = self._row_bounds
            low, high = np.concatenate([box_low, row_low]), np.concatenate([box_high, row_high])
            if check_rows(flat, rows, free, low, high):
                return self._unconstrained(flat)
        n_c = self._n_c
        qp = self._setup_solver(hessian, rows[:n_c], rows[n_c:])
        qp.set_box(self.health.low, self.health.high, self.health.failed)
        qp.seed(self._plan)
        return qp.solve(gradient, free[:n_c], free[n_c:])

    def _unconstrained(self, flat: np.ndarray) -> QpAnswer:
        return QpAnswer(
            plan=flat.reshape(self.config.horizon, self.n_rotors),  # flat is a new array
            sigma=self._no_slack,
            status="solved",  # exactly: the unconstrained answer meets every row
            capped=False,
            time_limited=False,
            iterations=0,
            residual=0.0,
        )

    def prediction(self, step: MpcStep) -> np.ndarray:
        """The linear model's predicted states ``x_1..x_N`` (N, 12 or 12 + n) for a plan
        (with ``linearisation="plan"``: the model of the last step solved)."""
        shape = (self.config.horizon, self.n_states)
        if self._ltv_last is not None:
            x_bar, gamma, u_bar = self._ltv_last
            return (x_bar + gamma @ (step.inputs.ravel() - u_bar)).reshape(shape)
        free = self._phi @ step.x0 + self._psi @ step.disturbance
        return (free + self._gamma @ step.inputs.ravel()).reshape(shape)

    def statistics(self) -> MpcStatistics:
        """Solve times, iterations and failures since the last :meth:`reset`."""
        return statistics(
            self._times, self._iterations, self._failures, self._limited, self._time_limited
        )

    def internals(self) -> dict:
        """:meth:`statistics` and the disturbance estimate, as a flat dict."""
        return mpc_internals(self.statistics(), self.disturbance)

    def __repr__(self) -> str:
        return f"LinearMpc({self.model.vehicle.name!r}, N={self.config.horizon}, {self.rate:g} Hz)"
