"""Linear MPC on the hover linearisation (or, as an option, along its previous plan).

The controller: each step forms the QP's vector ``z`` (the disturbance estimate and the
references in heading coordinates) in one compiled CasADi call, solves the condensed QP
(:class:`~rotoropt.mpc.CondensedQp`, built once) and applies the first command. The QP's
unconstrained answer (one product) is its exact answer when it meets every row; otherwise
OSQP gets the vectors (two more products), updates ``q``, ``l`` and ``u`` and warm-starts
from the previous answer shifted by one step. ``linearisation="plan"`` re-linearises along
the shifted previous plan every step, with the model's CasADi Jacobians.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from rotoropt._util.codegen import compiled_or_vm
from rotoropt._util.fast_call import BufferedFunction
from rotoropt._util.threads import one_blas_thread
from rotoropt.model import N_BODY_STATES, POSITION, PSI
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
from rotoropt.mpc._hover import input_box, measured_rotor_states, stage_weights, terminal_weight
from rotoropt.mpc._ltv import LINEARISATIONS, PlanProblem
from rotoropt.mpc._problem import CondensedQp, condensed_qp, without_yaw
from rotoropt.mpc._qp import CondensedOsqp, QpAnswer, condensed_osqp
from rotoropt.mpc._records import MpcStep
from rotoropt.mpc._records import internals as mpc_internals
from rotoropt.mpc._step_vector import step_vector_function
from rotoropt.mpc._unconstrained import RowCheck, exact_answer, no_slack
from rotoropt.vehicle._parts import Vehicle

__all__ = ["LinearMpc", "MpcStep", "SOLVERS"]

SOLVERS = ("auto", "osqp")
"""How :class:`LinearMpc` solves its QP: ``"auto"`` the unconstrained answer when it meets
every row (exact), else OSQP; ``"osqp"`` OSQP always."""


# The step Function's inputs (step_vector_function), by position.
_STATE, _ROTORS, _ROWS, _X_PREV, _S_PREV, _PSI_PREV, _P_PREV, _D, _ALPHA, _MEASURED = range(10)
_FEEDFORWARD, _OFFSET, _PINNED, _LOW, _HIGH = range(10, 15)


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
        shifted by one step with the model's CasADi Jacobians;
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
        self.model = model = as_model(vehicle_or_model, name="vehicle_or_model")
        self.config = config = config or MpcConfig()
        self.hover = hover = HoverModel(
            model, config.dt, lag=config.actuator_lag, speed_loop_gain=config.speed_loop_gain
        )
        self.preview = ReferencePreview(config.horizon, config.dt, reference)
        self.n_rotors, self.n_states = model.n_rotors, hover.n_states
        self._n_free = hover.n_states + len(DISTURBANCE_ROWS)  # z's [x0, d]
        q, r = stage_weights(hover, config)
        self.terminal = terminal_weight(hover, config)
        self.lqr_gain = np.linalg.solve(
            r + hover.b.T @ self.terminal @ hover.b, hover.b.T @ self.terminal @ hover.a
        )
        healthy = condensed_qp(hover, config, q, self.terminal, input_box(hover, config.omega_min))
        self._alpha = config.estimate_gain
        self._no_slack = no_slack(config.horizon)
        # The entries of z the gradient uses (the stage weight on the rotor states is zero,
        # so their references before the last step drop out): the row check's input.
        self._used = np.flatnonzero(np.any(healthy.gradient != 0, axis=0))
        function = step_vector_function(model, hover, config.horizon, linearisation, self._used)
        vectors, self.compiled = compiled_or_vm(function, compiled)
        self._vectors = BufferedFunction(vectors)
        # (QP, its OSQP, its row check) with and without the yaw error in the cost (see
        # set_rotor_health); the yaw-free one is built the first time it is needed.
        self._variants = {True: self._variant(healthy)}
        self._qp, self._osqp = self._variants[True][:2]
        self._plan_problem = None
        if linearisation == "plan":
            self._plan_problem = PlanProblem(hover, healthy, config, compiled)
        self.reset()

    def set_rotor_health(self, health: np.ndarray) -> None:
        """Rotor health (n,), 1 healthy, 0 failed (``fly`` calls this when it changes).

        A failed rotor's input is pinned at the bottom of its box, its voltage rows are
        released and the references are solved over the healthy rotors (docs/mpc.md, "Rotor
        health"). Where yaw authority is gone the yaw error leaves the cost: a second QP,
        set up once (a few ms) the first time it is needed.
        """
        healthy = self._variants[True][0]
        self.health = health_plan(self.hover, health, healthy.box)
        yaw = self.health.yaw_authority
        if yaw not in self._variants:
            self._variants[yaw] = self._variant(without_yaw(healthy))
        qp, osqp, check = self._variants[yaw]
        if osqp is not self._osqp:
            osqp.reset()
            self._qp, self._osqp = qp, osqp
        self._check = check if self.solver == "auto" else None
        self._osqp.set_box(self.health.low, self.health.high, self.health.failed)
        self._row_bounds = qp.bounds(self.health.low, self.health.high, self.health.failed)
        check.set_bounds(*self._row_bounds)
        args = self._vectors.args
        args[_FEEDFORWARD][:] = self.health.feedforward.ravel(order="F")
        args[_OFFSET][:] = self.health.offset
        args[_PINNED][:] = self.health.pinned
        args[_LOW][:], args[_HIGH][:] = self.health.low, self.health.high

    @property
    def rate(self) -> float:
        """Control rate (Hz)."""
        return self.config.rate

    @property
    def qp(self) -> CondensedQp:
        """The condensed QP on the hover model that the steps solve now (the yaw-free one
        while a rotor failure has taken the yaw authority)."""
        return self._qp

    def _variant(self, qp: CondensedQp) -> tuple[CondensedQp, CondensedOsqp, RowCheck]:
        """``qp``, set up in OSQP, and its unconstrained answer with the row check."""
        if np.any(np.delete(qp.gradient, self._used, axis=1)):
            raise RuntimeError(
                "internal: the yaw-free gradient uses an entry the healthy one does not"
            )
        rows = np.vstack([qp.soft, qp.voltage])
        check = RowCheck(qp.hessian, qp.gradient[:, self._used], rows, qp.free)
        return qp, condensed_osqp(qp, self.config), check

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
        self.disturbance = np.zeros(len(DISTURBANCE_ROWS))
        self._plan = np.zeros((self.config.horizon, self.n_rotors))
        self._applied = np.zeros(self.n_rotors)
        self._has_previous = False
        for i in (_X_PREV, _S_PREV, _PSI_PREV, _P_PREV):
            self._vectors.args[i][:] = 0.0
        self._times: list[float] = []
        self._iterations: list[int] = []
        self._failures = 0
        self._limited = 0
        self._time_limited = 0
        self.last_step: MpcStep | None = None
        self._osqp_warm = True
        if self._plan_problem is not None:
            self._plan_problem.last = None
        self._osqp.reset()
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
        previous = self._applied if previous is None else previous
        return measured_rotor_states(self.hover, state, previous, self.health.low, self.health.high)

    def solve(self, state: np.ndarray, rows: np.ndarray, *, estimate: bool = False) -> MpcStep:
        """Solve the QP for ``state`` ((12,) or (12 + n,)) and reference rows (N + 1, 11).

        With ``estimate`` the disturbance estimate is first updated from the previous
        step. Updates the plan, the warm start and the counters; returns the step.
        """
        state = np.asarray(state, dtype=float)
        # The step Function's inputs are written into its buffers in place; the previous
        # step's (x0, command, yaw, position) are already there (zero before the first).
        args = self._vectors.args
        args[_STATE][:] = state[:N_BODY_STATES]
        # The initial rotor states (rotor_states) are formed in the Function.
        measured = len(state) >= N_BODY_STATES + self.n_rotors
        args[_ROTORS][:] = (
            state[N_BODY_STATES : N_BODY_STATES + self.n_rotors] if measured else self._applied
        )
        args[_MEASURED][0] = measured
        args[_ROWS][:] = rows.ravel()
        args[_D][:] = self.disturbance
        args[_ALPHA][0] = self._alpha if (estimate and self._has_previous) else 0.0
        z, self._z_used = self._vectors()
        x0, disturbance = z[: self.n_states].copy(), z[self.n_states : self._n_free].copy()
        answer = self.solve_qp(z) if self._plan_problem is None else self._solve_plan(z)
        plan = answer.plan
        self._limited += answer.capped
        self._time_limited += answer.time_limited
        # NaN and inf propagate through the sum: one reduction instead of isfinite + all.
        failed = plan is None or not math.isfinite(float(disturbance.sum()))
        if failed:
            self._failures += 1
            plan = np.vstack([self._plan[1:], self._plan[-1:]])
        else:
            self.disturbance = disturbance
        if failed or answer.sigma is self._no_slack:  # no answer, or the exact one: zero
            slack = np.zeros((self.config.horizon, len(self._qp.soft_limits)))
        else:  # the allowance sigma_k limit_j of each soft row (sigma_k is relative)
            slack = answer.sigma[:, None] * self._qp.soft_limits[None, :]
        # The QP meets the box to its tolerance; the applied input meets it exactly.
        applied = np.minimum(np.maximum(plan[0], self.health.low), self.health.high)
        self._plan, self._applied = plan, applied
        self._iterations.append(answer.iterations)
        if not failed:
            self._has_previous = True
            args[_X_PREV][:] = x0
            args[_S_PREV][:] = applied
            args[_PSI_PREV][0] = state[PSI]
            args[_P_PREV][:] = state[POSITION]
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

    def solve_qp(self, z: np.ndarray) -> QpAnswer:
        """The answer of the hover QP (:attr:`qp`) for a step's vector ``z``.

        The unconstrained answer when it meets every row (``solver="auto"``), else OSQP,
        warm-started from the shifted previous answer. A subclass may solve the same QP
        another way (``benchmarks/mpc_baselines.py`` does): :meth:`CondensedQp.split`
        gives ``z``'s parts, :attr:`qp` the matrices and :attr:`health` the box.

        Parameters
        ----------
        z : (nx + 6 + N nx + N n,) array
            ``[x0, d, x_ref, s_ref]`` (:meth:`CondensedQp.split`).

        Returns
        -------
        QpAnswer
            The plan (N, n), or ``None`` when the solver found no answer (the step then
            applies the shifted previous plan).
        """
        if self._check is not None:
            flat = self._check.solve(self._z_used, z[: self._n_free])
            if flat is not None:
                self._osqp_warm = False
                return exact_answer(flat.reshape(self.config.horizon, self.n_rotors))
        if not self._osqp_warm:  # the last answer was not OSQP's: start it from that one
            self._osqp.seed(self._plan)
            self._osqp_warm = True
        free = self._qp.free @ z[: self._n_free]
        n_c = len(self._qp.soft)
        return self._osqp.solve(self._qp.gradient @ z, free[:n_c], free[n_c:])

    def _solve_plan(self, z: np.ndarray) -> QpAnswer:
        """The QP linearised along the shifted previous plan (``linearisation="plan"``)."""
        parts = self._qp.split(z)
        # No plan yet: linearise along the input references.
        u_bar = parts[3] if not self._has_previous else np.vstack([self._plan[1:], self._plan[-1:]])
        u_bar = np.minimum(np.maximum(u_bar, self.health.low), self.health.high)
        return self._plan_problem.solve(
            parts,
            u_bar,
            self.health,
            self._row_bounds,
            unconstrained=self.solver == "auto",
            seed=self._plan,
        )

    def prediction(self, step: MpcStep) -> np.ndarray:
        """The linear model's predicted states ``x_1..x_N`` (N, 12 or 12 + n) for a plan
        (with ``linearisation="plan"``: the model of the last step solved)."""
        shape = (self.config.horizon, self.n_states)
        if self._plan_problem is not None and self._plan_problem.last is not None:
            x_bar, gamma, u_bar = self._plan_problem.last
            return (x_bar + gamma @ (step.inputs.ravel() - u_bar)).reshape(shape)
        qp = self._qp
        free = qp.phi @ step.x0 + qp.psi @ step.disturbance
        return (free + qp.gamma @ step.inputs.ravel()).reshape(shape)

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
