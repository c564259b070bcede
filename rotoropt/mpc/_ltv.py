r"""The linear MPC linearised along its previous plan (``linearisation="plan"``).

The hover linearisation is poor where the vehicle flies far from hover: on the fast
circle (31 deg of tilt) the thrust's direction and the drag differ from the hover model
by several m/s^2, which the disturbance estimate follows only with its lag. Here, as in
the RTI of the nonlinear MPC, every step linearises the model along the previous plan
shifted by one step, ``U_bar = (s_1, ..., s_{N-1}, s_{N-1})``:

- ``X_bar`` is the forward simulation of ``U_bar`` from the measured state with the
  model's own discrete step (:func:`heading_step`: two RK4 substeps of
  :attr:`Model.dynamics` with the exact rotor lag, written in the LMPC's heading
  coordinates; the NMPC predicts with one RK4 step instead), with the current
  disturbance estimate;
- ``A_k = dF/dx`` and ``B_k = dF/ds`` are CasADi's Jacobians of that step at
  ``(x_bar_k, u_bar_k)``: one symbolic model, no second copy of the physics;
- the prediction is ``X = X_bar + Gamma (U - U_bar)`` with ``Gamma`` the time-varying
  condensing (:func:`condense_ltv`), and the QP is the hover one with ``Gamma`` and the
  affine part in place of the hover model's.

The QP's Hessian and rows then change every step; they are formed in numpy (one BLAS
product for the Hessian) and solved as in the hover case: the unconstrained answer when
it meets every row, else OSQP, set up for that step.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import scipy.linalg

from rotoropt.model import N_BODY_STATES, PHI, POSITION, PSI, ROTOR_SPEEDS, THETA, VELOCITY
from rotoropt.model._integrators import RK4, explicit_rk_step
from rotoropt.mpc._nmpc_model import FLOOR, lag_step
from rotoropt.mpc._problem import yaw_free_weights
from rotoropt.mpc._qp import QpAnswer, condensed_osqp
from rotoropt.mpc._unconstrained import check_rows, exact_answer
from rotoropt.physics._frames import rotation_inertial_from_body

__all__ = ["LINEARISATIONS", "PlanProblem", "condense_ltv", "heading_step", "stage_function"]

LINEARISATIONS = ("hover", "plan")
"""Where :class:`~rotoropt.LinearMpc` linearises: once at hover, or every step along the
previous plan."""


def heading_step(model, hover, dt: float) -> ca.Function:
    """``F(x, s, d) -> x_next``: one MPC step of the model in heading coordinates.

    ``x`` (12,) or (12 + n,) as :class:`~rotoropt.LinearMpc`'s state (position and yaw
    relative to the vehicle's own at the step's start, velocity inertial in the heading
    frame, rotor states last with the actuator lag); ``s`` the commands (n,); ``d`` the
    disturbance (6,). The model's dynamics do not depend on the heading (gravity is
    vertical, no wind), so its step serves in the turned frame; only the velocity is
    converted between the heading frame and the body axes the model integrates.
    """
    n = model.n_rotors
    sym = ca.SX if model.symbol is ca.SX else ca.MX
    if hover.lag is None:
        x, s, d = sym.sym("x", N_BODY_STATES), sym.sym("s", n), sym.sym("d", 6)
        omega = hover.omega_hover * ca.sqrt(ca.fmax(1 + s, FLOOR))
        xdot = model.dynamics(x, omega) + ca.DM(hover.inject) @ d
        step = explicit_rk_step(ca.Function("ltv_f", [x, s, d], [xdot]), dt, RK4)
    else:
        step = lag_step(model, hover, dt, sym)
    x, s, d = sym.sym("x", hover.n_states), sym.sym("s", n), sym.sym("d", 6)
    body = rotation_inertial_from_body(x[PHI], x[THETA], x[PSI]).T @ x[VELOCITY]
    after = step(ca.vertcat(x[POSITION], body, x[PHI:]), s, d)
    heading = rotation_inertial_from_body(after[PHI], after[THETA], after[PSI]) @ after[VELOCITY]
    moved = ca.vertcat(after[POSITION], heading, after[PHI:])
    return ca.Function("ltv_heading_step", [x, s, d], [moved], ["x", "s", "d"], ["x_next"])


def stage_function(step: ca.Function) -> ca.Function:
    """``(x, s, d) -> (x_next, A, B)``: ``step`` and its Jacobians ``A = dF/dx`` (nx, nx),
    ``B = dF/ds`` (nx, n), dense."""
    x, s, d = (ca.SX.sym(step.name_in(i), step.sparsity_in(i)) for i in range(3))
    moved = step(x, s, d)
    jacobians = [ca.densify(ca.jacobian(moved, x)), ca.densify(ca.jacobian(moved, s))]
    return ca.Function("ltv_stage", [x, s, d], [moved, *jacobians], ["x", "s", "d"],
                       ["x_next", "A", "B"])  # fmt: skip


def condense_ltv(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``Gamma`` (N, nx, nN) of ``dX = Gamma dU`` for ``dx_{k+1} = A_k dx_k + B_k du_k``,
    ``dx_0 = 0``; ``a`` (N, nx, nx), ``b`` (N, nx, n). Block row k is the state x_{k+1}."""
    horizon, nx, n = b.shape
    gamma = np.zeros((horizon, nx, n * horizon))
    for k in range(horizon):
        if k:
            gamma[k, :, : n * k] = a[k] @ gamma[k - 1, :, : n * k]
        gamma[k, :, n * k : n * (k + 1)] = b[k]
    return gamma


class PlanProblem:
    """The condensed QP's matrices along the shifted previous plan, every step.

    Parameters
    ----------
    hover : HoverModel
        With or without the actuator lag.
    qp : CondensedQp
        The hover QP: its weights, soft rows, voltage slopes and box serve the plan's QP.
    config : MpcConfig
        The slack weights and OSQP settings of the per-step QP.
    compiled : bool, optional
        Compile the stage Function to C, as ``LinearMpc(compiled=...)``.
    """

    def __init__(self, hover, qp, config, compiled: bool | None) -> None:
        from rotoropt._util.codegen import compiled_or_vm
        from rotoropt._util.fast_call import BufferedFunction

        self.horizon, self.n, self.nx = qp.horizon, hover.n_inputs, hover.n_states
        self.qp, self.config = qp, config
        step = heading_step(hover.model, hover, hover.dt)
        # The stage (about 2e5 SX instructions with the full rotor model) compiled on its
        # own and called N times: 0.12 ms a call; CasADi's mapaccum of the same compiled
        # stage took 6.4 ms for the 20 (same run), compiled as a whole 10.7 ms.
        function, self.compiled = compiled_or_vm(stage_function(step), compiled)
        self._stage = BufferedFunction(function)
        self._soft = qp.soft_matrix / qp.soft_limits[:, None]
        weights = {
            True: (qp.stage_weight, qp.terminal_weight),
            False: yaw_free_weights(qp.stage_weight, qp.terminal_weight),
        }
        self._weights = {
            yaw: np.stack([stage] * (self.horizon - 1) + [terminal])
            for yaw, (stage, terminal) in weights.items()
        }
        self._r = config.weights.input
        self._voltage = qp.voltage_slopes
        self.last: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        """``(x_bar (N nx,), Gamma (N nx, N n), u_bar (N n,))`` of the last step solved."""

    def solve(self, parts, u_bar, health, bounds, *, unconstrained: bool, seed) -> QpAnswer:
        """The plan's QP for one step, linearised along ``u_bar`` (N, n).

        ``parts`` is ``(x0, d, x_ref, s_ref)`` of the step's vector
        (:meth:`CondensedQp.split`), ``health`` the rotor-health plan (``LinearMpc.health``)
        and ``bounds`` its ``(box low, box high, row low, row high)``
        (:meth:`CondensedQp.bounds`). With ``unconstrained`` the unconstrained answer is
        returned when it meets every row; else OSQP, set up for this step and warm-started
        from ``seed`` (N, n) shifted by one step.
        """
        x0, d, x_ref, s_ref = parts
        hessian, gradient, rows, free, x_bar, gamma = self.build(
            x0, d, x_ref.ravel(), s_ref.ravel(), u_bar, health.yaw_authority
        )
        n_u = self.horizon * self.n
        self.last = (x_bar, gamma.reshape(self.horizon * self.nx, n_u), u_bar.ravel())
        if unconstrained:
            flat = -scipy.linalg.cho_solve(scipy.linalg.cho_factor(hessian), gradient)
            box_low, box_high, row_low, row_high = bounds
            low, high = np.concatenate([box_low, row_low]), np.concatenate([box_high, row_high])
            if check_rows(flat, rows, free, low, high):
                return exact_answer(flat.reshape(self.horizon, self.n))
        n_c = len(self.qp.soft)
        osqp = condensed_osqp(self.qp, self.config, hessian, rows[:n_c], rows[n_c:])
        osqp.set_box(health.low, health.high, health.failed)
        osqp.seed(seed)
        return osqp.solve(gradient, free[:n_c], free[n_c:])

    def build(self, x0, d, x_ref, s_ref, u_bar, yaw_authority: bool):
        """``(hessian, gradient, rows, free, x_bar, gamma)`` for this step.

        ``x0`` (nx,), ``d`` (6,), ``x_ref`` (N nx,) and ``s_ref`` (N n,) as the hover QP's
        ``z``, ``u_bar`` (N, n) the linearisation's inputs. ``rows``/``free``: the soft
        rows, then the voltage rows (if any), ``values = rows @ S + free``; ``x_bar``
        (N nx,) the simulated states, ``gamma`` (N, nx, N n).
        """
        horizon, n, nx = self.horizon, self.n, self.nx
        stage = self._stage
        x_bar, a, b = (
            np.empty((horizon, nx)),
            np.empty((horizon, nx, nx)),
            np.empty((horizon, nx, n)),
        )
        stage.args[0][:], stage.args[2][:] = x0, d
        for k in range(horizon):
            stage.args[1][:] = u_bar[k]
            stage._evaluate()
            moved, jac_x, jac_s = stage.results
            # Column-major results: the transposes of C-ordered (cols, rows) views.
            x_bar[k], a[k], b[k] = moved, jac_x.reshape(nx, nx).T, jac_s.reshape(n, nx).T
            stage.args[0][:] = moved
        x_bar = x_bar.ravel()
        gamma = condense_ltv(a, b)
        flat = gamma.reshape(horizon * nx, horizon * n)
        # Affine part: X = offset + Gamma U.
        offset = x_bar - flat @ u_bar.ravel()
        weighted = np.matmul(self._weights[yaw_authority], gamma).reshape(flat.shape)
        hessian = flat.T @ weighted + self._r * np.eye(horizon * n)
        gradient = weighted.T @ (offset - x_ref) - self._r * s_ref
        soft_rows = np.matmul(self._soft, gamma).reshape(-1, horizon * n)
        soft_free = (offset.reshape(horizon, nx) @ self._soft.T).ravel()
        rows, free = [soft_rows], [soft_free]
        if self._voltage is not None:
            a_c, a_s = self._voltage
            # v_k = a_c s_c,k + a_s s_k; s_0 measured, s_k (k >= 1) the rotor rows of x_k.
            lagged = np.vstack(
                [np.zeros((n, horizon * n)), gamma[:-1, N_BODY_STATES:, :].reshape(-1, horizon * n)]
            )
            gain = np.tile(a_s, horizon)
            rows.append(np.kron(np.eye(horizon), np.diag(a_c)) + gain[:, None] * lagged)
            rotor = np.concatenate(
                [x0[ROTOR_SPEEDS], offset.reshape(horizon, nx)[:-1, N_BODY_STATES:].ravel()]
            )
            free.append(gain * rotor)
        return hessian, gradient, np.vstack(rows), np.concatenate(free), x_bar, gamma
