"""Nonlinear MPC on the full model: multiple shooting, real-time iteration or ipopt.

Prediction model: one explicit Runge-Kutta step per control step of the plant's model
with the closed-form inflow (RK4, one step; see
:data:`~rotoropt.mpc._nmpc_model.PREDICTION_LAG_SUBSTEPS`), driven (with
``actuator_lag``, the default) by the rotor states ``s`` of ``fly``'s speed loop, a
first-order lag of the commands ``s_c`` solved exactly within the step, plus a constant
acceleration disturbance ``d`` on the velocity and rate rows, estimated online from the
one-step prediction error.

Variables ``w = (x_0..x_N, s_c,0..s_c,N-1, sigma_1..sigma_N)``, positions relative to
the vehicle, yaw unwrapped near the current yaw. Cost: a least-squares residual (the
state error in the reference's heading frame weighted by ``Q`` and, at the end, by the
hover LQR's Riccati matrix, as in the LMPC; input errors by ``R``; relative slacks by
``rho_2``) plus
the L1 slack term ``rho_1 sum sigma``. Constraints: ``x_0`` measured, ``x_{k+1} =
F(x_k, s_c,k, d)``, the rotor box, ``|c(x_k)| <= limit (1 + sigma_k)``, ``sigma >= 0``
and the speed loop's voltage rows (as in :class:`LinearMpc`).

``solver="rti"``: one Gauss-Newton SQP step per control step (real-time iteration);
``solver="ipopt"``: the same NLP solved to convergence, for reference.
"""

from __future__ import annotations

import math
import time
from functools import partial
from pathlib import Path

import casadi as ca
import numpy as np

from rotoropt._util.codegen import compiled_or_vm
from rotoropt._util.fast_call import BufferedFunction
from rotoropt._util.threads import one_blas_thread
from rotoropt.model._model import Model
from rotoropt.model._resolve import as_model
from rotoropt.mpc._config import (
    DISTURBANCE_ROWS,
    HoverModel,
    MpcConfig,
    MpcStatistics,
    ReferencePreview,
    statistics,
)
from rotoropt.mpc._health import health_plan
from rotoropt.mpc._hover import input_box, measured_rotor_states, terminal_weight
from rotoropt.mpc._nmpc_ipopt import IpoptReference
from rotoropt.mpc._nmpc_model import (
    PREDICTION_INFLOW_STEPS,
    prediction_model,
    prediction_step,
    reference_function,
    soft_quantities,
    state_error,
)
from rotoropt.mpc._records import internals as mpc_internals
from rotoropt.mpc._rti import ShootingQp
from rotoropt.physics._rigid_body import N_BODY_STATES, PSI, ROTOR_SPEEDS
from rotoropt.vehicle._parts import Vehicle

__all__ = ["NonlinearMpc"]


class NonlinearMpc:
    """Nonlinear MPC (multiple shooting, RTI with OSQP or ipopt), a controller for ``fly``.

    Parameters
    ----------
    vehicle_or_model : Vehicle, Model, preset name or vehicle-file path
    config : MpcConfig
        As for :class:`LinearMpc`; the same weights give the same cost near hover.
    reference : Reference, optional
        Trajectory to preview over the horizon.
    solver : {"rti", "ipopt"}
        One SQP step per control step, or ipopt to convergence.
    scaling : int
        OSQP's Ruiz scaling iterations for the RTI QP [4]. Each matrix update redoes
        the scaling, but with the rotor states and the L1 slack the unscaled QP (0)
        needs several times more ADMM iterations on a 2 m step; 1-2 iterations need
        three times more on the circle, 4 as few as 10 and less time per update.
    compiled : bool, optional
        Compile the stage Jacobians to C (cached on disk): ``None`` when a compiler is
        present, ``True`` to require one, ``False`` for CasADi's SX virtual machine.
    qp_rho : float
        OSQP's ADMM penalty for the (scaled) RTI QP [1.0], in place of ``config.rho``.
    riccati : bool
        RTI: take the QP's exact answer from a Riccati recursion whenever no inequality
        row is active, OSQP only when one is (:mod:`rotoropt.mpc._riccati`) [True];
        ``False``: OSQP on every step.
    inflow_steps : int
        Newton steps on Glauert's inflow equation in the prediction model [0: its
        closed-form start, see :mod:`rotoropt.mpc._nmpc_model`]; 8 is the plant's model.

    Notes
    -----
    Controller protocol as :class:`LinearMpc`: :attr:`rate`, :meth:`reset`,
    ``mpc(t, state, row) -> omega (n,)``, :meth:`statistics`.
    """

    @one_blas_thread()
    def __init__(
        self,
        vehicle_or_model: Vehicle | Model | str | Path,
        *,
        config: MpcConfig | None = None,
        reference=None,
        solver: str = "rti",
        scaling: int = 4,
        compiled: bool | None = None,
        qp_rho: float = 1.0,
        riccati: bool = True,
        inflow_steps: int = PREDICTION_INFLOW_STEPS,
    ) -> None:
        if solver not in ("rti", "ipopt"):
            raise ValueError(f"solver = {solver!r}: choose 'rti' or 'ipopt'")
        if not isinstance(riccati, bool):
            raise TypeError(f"riccati = {riccati!r}: must be True or False")
        if not (isinstance(inflow_steps, int) and inflow_steps >= 0):
            raise ValueError(f"inflow_steps = {inflow_steps!r}: must be an integer >= 0")
        self._riccati, self._inflow_steps = riccati, inflow_steps
        model = as_model(vehicle_or_model, name="vehicle_or_model")
        self.model, self.solver = model, solver
        self.config = config = config or MpcConfig()
        # The hover model (as the linear MPC's) gives the references, the rotor lag, the
        # LQR terminal weight and the input box.
        self.hover = HoverModel(
            model, config.dt, lag=config.actuator_lag, speed_loop_gain=config.speed_loop_gain
        )
        self.terminal = terminal_weight(self.hover, config)
        self.preview = ReferencePreview(config.horizon, config.dt, reference)
        self.n_rotors, self.n_states = model.n_rotors, self.hover.n_states
        self._s_low, self._s_high = input_box(self.hover, config.omega_min)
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

    def _build(self) -> None:
        cfg, hover, n, horizon = self.config, self.hover, self.n_rotors, self.config.horizon
        nx = self.n_states
        predictor = self.prediction_model = prediction_model(self.model, self._inflow_steps)
        sym = ca.SX if predictor.symbol is ca.SX else ca.MX
        self.step = prediction_step(predictor, hover, cfg.dt, sym)
        # The one-step prediction and the references run every control step: compiled too.
        self._predict = BufferedFunction(compiled_or_vm(self.step, self._compiled)[0])
        e_rows = list(DISTURBANCE_ROWS)
        self._observer = np.linalg.pinv(hover.e[e_rows])

        n_x, n_s, n_soft = nx * (horizon + 1), n * horizon, horizon
        w = sym.sym("w", n_x + n_s + n_soft)
        states = ca.reshape(w[:n_x], nx, horizon + 1)
        inputs = ca.reshape(w[n_x : n_x + n_s], n, horizon)
        slack = w[n_x + n_s :]
        # Parameters: measured state (relative position, rotor states), disturbance, state
        # references (position, inertial velocity, attitude, rates, rotor states) and input
        # references.
        x0, dist = sym.sym("x0", nx), sym.sym("d", 6)
        x_ref = sym.sym("x_ref", nx, horizon + 1)
        s_ref = sym.sym("s_ref", n, horizon)
        params = ca.vertcat(x0, dist, ca.vec(x_ref), ca.vec(s_ref))

        q_sqrt, p_sqrt = self._weights()
        r_sqrt = math.sqrt(cfg.weights.input)
        limits = ca.DM(cfg.soft_limits())
        residuals, defects, soft = [], [states[:, 0] - x0], []
        for k in range(horizon):
            xk, xn = states[:, k], states[:, k + 1]
            defects.append(xn - self.step(xk, inputs[:, k], dist))
            residuals.append(r_sqrt * (inputs[:, k] - s_ref[:, k]))
            error = state_error(xn, x_ref[:, k + 1])
            residuals.append(ca.DM(p_sqrt if k == horizon - 1 else q_sqrt) @ error)
            c = soft_quantities(xn, cfg.tilt_faces()) / limits
            soft += [c - slack[k], c + slack[k]]
        if hover.lag is not None:
            a_c, a_s, _, _ = hover.lag.voltage_rows()
            soft += [ca.DM(a_c) * inputs[:, k] + ca.DM(a_s) * states[ROTOR_SPEEDS, k]
                     for k in range(horizon)]  # fmt: skip
        residuals.append(math.sqrt(cfg.weights.slack) * slack)
        residual = ca.vertcat(*residuals)
        equality, soft_rows = ca.vertcat(*defects), ca.vertcat(*soft)
        self._sizes = (n_x, n_s, n_soft, equality.numel(), soft_rows.numel())
        objective = 0.5 * ca.sumsqr(residual) + cfg.weights.slack_linear * ca.sum1(slack)
        if self.solver == "ipopt":
            self._ipopt = IpoptReference(w, params, objective, equality, soft_rows, self._sizes)
        else:
            self._build_rti()
        references = reference_function(self.hover, self.config.horizon, self.n_rotors)
        self._references = BufferedFunction(compiled_or_vm(references, self._compiled)[0])

    def set_rotor_health(self, health: np.ndarray) -> None:
        """Rotor health (n,), 1 healthy, 0 failed (``fly`` calls this when it changes);
        as :meth:`LinearMpc.set_rotor_health`: pinned inputs, released voltage rows,
        references over the healthy rotors, the yaw error out of the cost where yaw
        authority is gone (RTI; the ipopt reference solver keeps its cost), nothing
        rebuilt."""
        self.health = health_plan(self.hover, health, (self._s_low, self._s_high))
        if self.solver == "rti":
            self._qp.set_box(self.health.low, self.health.high, self.health.failed)
            self._qp.set_weights(self._stage_weights[self.health.yaw_authority])
        self._references.args[-3][:] = self.health.feedforward.ravel(order="F")
        self._references.args[-2][:] = self.health.offset
        self._references.args[-1][:] = self.health.pinned

    def _build_rti(self) -> None:
        """The structured Gauss-Newton QP (pattern fixed here, values per step)."""
        cfg, horizon = self.config, self.config.horizon
        q_sqrt, p_sqrt = self._weights()
        weights = np.array([q_sqrt] * (horizon - 1) + [p_sqrt])
        yaw_free = weights.copy()
        yaw_free[:, :, PSI] = 0.0  # the yaw error's column: out of the cost
        self._stage_weights = {True: weights, False: yaw_free}
        settings = cfg.osqp_settings(scaling=self._scaling, rho=self._qp_rho)
        lag = self.hover.lag
        self._qp = ShootingQp(
            self.step,
            state_error,
            partial(soft_quantities, faces=cfg.tilt_faces()),
            weights,
            cfg.weights.input,
            cfg.weights.slack,
            (self._s_low, self._s_high),
            cfg.soft_limits(),
            settings,
            slack_linear=cfg.weights.slack_linear,
            voltage=lag.voltage_rows() if lag is not None else None,
            compiled=self._compiled,
            riccati=self._riccati,
        )

    def _weights(self) -> tuple[np.ndarray, np.ndarray]:
        """Square roots of the stage weight (on the 12 errors; none on the rotor states)
        and of the hover LQR's Riccati terminal weight (the LMPC's), both (nx, nx)."""
        q = np.zeros((self.n_states, self.n_states))
        q[:N_BODY_STATES, :N_BODY_STATES] = np.sqrt(self.config.weights.state_matrix())
        # Symmetric square root: P is singular along rotor states with no effect (n > 4).
        values, vectors = np.linalg.eigh(self.terminal)
        return q, np.sqrt(np.maximum(values, 0.0))[:, None] * vectors.T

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
        self._applied = np.zeros(self.n_rotors)
        self._guess: np.ndarray | None = None
        self._previous: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._times: list[float] = []
        self._iterations: list[int] = []
        self._failures = 0
        self._limited = 0
        self._time_limited = 0
        self._guarded = 0
        self._reinitialised = 0
        self.unconstrained_steps = 0
        """RTI steps since :meth:`reset` that took the Riccati answer (no OSQP solve)."""
        if self.solver == "rti":
            self._qp.reset()
        self.set_rotor_health(np.ones(self.n_rotors))

    def __call__(self, t: float, state: np.ndarray, reference_row: np.ndarray) -> np.ndarray:
        """Rotor speed command (n,) rad/s for the measured ``state`` (12,) or (12 + n,)."""
        start = time.perf_counter()
        state = np.asarray(state, dtype=float)
        rows = self.preview.rows(t, np.asarray(reference_row, dtype=float))
        self._estimate(state[:N_BODY_STATES])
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
        """The NLP parameter vector for ``state`` ((12,) or (12 + n,), see
        :func:`~rotoropt.mpc._hover.measured_rotor_states`) and reference rows (N + 1, 11)."""
        # A failed rotor's state is pinned like its input: it gives no thrust, whatever it spins.
        s_meas = measured_rotor_states(
            self.hover, state, self._applied, self.health.low, self.health.high
        )
        body = state[:N_BODY_STATES]
        x0, x_ref, s_ref = self._references(body, s_meas, rows.ravel(), self.disturbance)
        return np.concatenate([x0, self.disturbance, x_ref, s_ref])

    def solve(self, state: np.ndarray, rows: np.ndarray, *, iterations: int = 1) -> np.ndarray:
        """One control step (``iterations`` SQP steps for RTI); the rotor speeds (n,) rad/s."""
        params = self.parameters(state, rows)
        guess = self._shifted_guess(state, params)
        if self.solver == "ipopt":
            w, ok, count = self._ipopt.solve(
                guess, params, self.health, self.config, self.hover.lag
            )
        else:
            w, ok, count = guess, True, 0
            for _ in range(iterations):
                w, ok_i, used = self._sqp_step(w, state, params)
                ok, count = ok and ok_i, count + used
        if not ok:
            self._failures += 1
        self._iterations.append(count)
        self._guess = w
        n_x = self._sizes[0]
        s0 = np.clip(w[n_x : n_x + self.n_rotors], self.health.low, self.health.high)
        self._previous = (params[: self.n_states].copy(), s0, state[0:3].copy())
        self._applied = s0
        return self.hover.speeds(s0)

    def _shifted_guess(self, state: np.ndarray, params: np.ndarray) -> np.ndarray:
        """The previous solution one step on, about the new position; ``x_0`` measured."""
        horizon, n = self.config.horizon, self.n_rotors
        n_x, n_s, n_soft, _, _ = self._sizes
        nx = self.n_states
        x0 = params[:nx]
        if self._guess is None:
            return np.concatenate([np.tile(x0, horizon + 1), np.zeros(n_s + n_soft)])
        w, out = self._guess, np.empty_like(self._guess)
        old = w[:n_x].reshape(horizon + 1, nx)
        states = out[:n_x].reshape(horizon + 1, nx)
        states[:-1], states[-1] = old[1:], old[-1]
        states[:, 0:3] -= state[0:3] - self._previous[2]
        # Keep the guessed yaw continuous with the measured one.
        states[:, PSI] -= 2 * np.pi * np.round((old[1, PSI] - x0[PSI]) / (2 * np.pi))
        end_s, end = n_x + n_s, n_x + n_s + n_soft
        out[n_x : end_s - n], out[end_s - n : end_s] = w[n_x + n : end_s], w[end_s - n : end_s]
        out[end_s : end - 1], out[end - 1] = w[end_s + 1 : end], w[end - 1]
        return out

    def _sqp_step(self, w: np.ndarray, state: np.ndarray, params: np.ndarray):
        """One guarded Gauss-Newton SQP step from ``w``: ``(w', solved, QP iterations)``."""
        horizon, n, nx = self.config.horizon, self.n_rotors, self.n_states
        x_ref = params[nx + 6 : nx + 6 + nx * (horizon + 1)].reshape(horizon + 1, nx)
        s_ref = params[nx + 6 + nx * (horizon + 1) :].reshape(horizon, n)
        step = self._qp.step(w, params[:nx], x_ref[1:], s_ref, params[nx : nx + 6])
        self._limited += step.iteration_limited
        self._time_limited += step.time_limited
        self._guarded += step.guarded
        self._reinitialised += not step.solved
        self.unconstrained_steps += step.unconstrained
        return step.w, step.solved, step.iterations

    def plan(self) -> tuple[np.ndarray, np.ndarray]:
        """The last solution: states (N + 1, 12 or 12 + n), positions relative to the
        vehicle at the solve, and inputs (N, n) as relative speed-squared deviations."""
        if self._guess is None:
            raise ValueError("no plan yet: call the controller or solve() first")
        n_x, n_s = self._sizes[0], self._sizes[1]
        states = self._guess[:n_x].reshape(self.config.horizon + 1, self.n_states)
        return states, self._guess[n_x : n_x + n_s].reshape(self.config.horizon, self.n_rotors)

    def statistics(self) -> MpcStatistics:
        """Solve times, iterations and failures since the last :meth:`reset`."""
        return statistics(
            self._times,
            self._iterations,
            self._failures,
            self._limited,
            self._time_limited,
            self._guarded,
            self._reinitialised,
        )

    def internals(self) -> dict:
        """:meth:`statistics` and the disturbance estimate, as a flat dict."""
        return mpc_internals(self.statistics(), self.disturbance)

    def __repr__(self) -> str:
        c, name = self.config, self.model.vehicle.name
        return f"NonlinearMpc({name!r}, N={c.horizon}, {c.rate:g} Hz, {self.solver})"
