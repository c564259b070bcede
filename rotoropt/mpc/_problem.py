r"""The linear MPC's condensed QP on the hover model, as data (:class:`CondensedQp`).

The state ``x`` is the 12-vector in heading coordinates (relative to the vehicle's own
position and yaw; docs/mpc.md), extended with the actuator lag by the rotor states ``s``,
the relative rotor speed-squared deviations, which follow the commands ``s_c`` (the inputs)
through ``fly``'s closed speed loop. With ``x_{k+1} = A x_k + B s_c,k + E d`` (``d`` a
constant acceleration disturbance, estimated online) the states are eliminated (condensing):
``X = Phi x_0 + Gamma S + Psi d``, so the QP has only the ``n N`` commands and one slack per
step as variables:

.. math::

    \min_{S, \sigma \ge 0} \sum_{k=1}^{N} \|x_k - r_k\|^2_{Q_k}
        + \sum_{k=0}^{N-1} \|s_{c,k} - s^{ref}_k\|^2_R
        + \tfrac{\rho_2}{2} \|\sigma\|^2 + \rho_1 \mathbf{1}^T\sigma
    \quad \text{s.t.} \quad s_{min} \le s_{c,k} \le s_{max},
    \quad |c_j x_k| \le \bar c_j (1 + \sigma_k),
    \quad v_{min} \le a_c s_{c,k} + a_s s_k \le v_{max}

with ``Q_N`` the discrete Riccati solution (so the unconstrained MPC is the LQR of the same
model), soft limits on roll, pitch and the speeds relative to their limits, one slack
``sigma_k`` per step (an exact L1 penalty ``rho_1`` plus the quadratic ``rho_2``), and the
speed loop's linearised voltage kept in its range (hard rows, always feasible). Every
matrix is fixed: a step only forms the vector ``z = [x0, d, x_ref, s_ref]`` and from it,
by two products, the gradient and the input-free parts of the rows.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from rotoropt.model import N_BODY_STATES, PSI, ROTOR_SPEEDS
from rotoropt.mpc._condense import condense
from rotoropt.mpc._config import DISTURBANCE_ROWS

__all__ = ["CondensedQp", "condensed_qp", "without_yaw", "yaw_free_weights"]

_N_DISTURBANCES = len(DISTURBANCE_ROWS)


@dataclass(frozen=True, eq=False)
class CondensedQp:
    r"""The linear MPC's condensed QP on its hover model (``LinearMpc.qp``).

    ``nx`` is the state count (12, or ``12 + n`` with the actuator lag), ``n`` the rotor
    count, ``N`` the horizon; ``S`` (N n,) stacks the commands ``s_c,0..s_c,N-1``
    (relative speed-squared deviations, dimensionless) and ``X`` (N nx,) the predicted
    states ``x_1..x_N``. A step's data is the vector ``z`` (:meth:`split`): the QP is
    ``min 1/2 S^T H S + (G z)^T S`` plus the slack terms, with row values
    ``[soft; voltage] @ S + free @ z[:nx + 6]``.
    """

    a: np.ndarray
    """(nx, nx) discrete state matrix of ``x_{k+1} = a x_k + b s_c,k + e d``."""
    b: np.ndarray
    """(nx, n) discrete input matrix."""
    e: np.ndarray
    """(nx, 6) discrete disturbance matrix (``d``: body-axis accelerations, m/s^2, then
    angular accelerations, rad/s^2)."""
    phi: np.ndarray
    """(N nx, nx) ``Phi`` of ``X = Phi x_0 + Gamma S + Psi d``."""
    gamma: np.ndarray
    """(N nx, N n) ``Gamma``, lower block-triangular."""
    psi: np.ndarray
    """(N nx, 6) ``Psi``."""
    stage_weight: np.ndarray
    """(nx, nx) ``Q`` on ``x_k - r_k``, k = 1..N-1 (zero on the rotor states)."""
    terminal_weight: np.ndarray
    """(nx, nx) ``Q_N``: the discrete Riccati solution of the hover LQR."""
    input_weight: np.ndarray
    """(n, n) ``R`` on ``s_c,k - s_ref,k``."""
    hessian: np.ndarray
    """(N n, N n) ``H = Gamma^T Q_bar Gamma + I_N kron R`` (positive definite)."""
    gradient: np.ndarray
    """(N n, len(z)) ``G``: the gradient in ``S`` is ``G @ z``."""
    soft_matrix: np.ndarray
    """(7, nx) the soft rows ``c_j`` on one state: four tilt faces, three velocities."""
    soft_limits: np.ndarray
    """(7,) their limits ``c_bar_j`` (rad, m/s)."""
    soft: np.ndarray
    """(7 N, N n) the soft rows on ``S`` relative to their limits, ``c_j x_k / c_bar_j``
    (step-major: seven rows per step, one slack per step)."""
    voltage: np.ndarray
    """(n_v, N n) the speed loop's voltage rows ``a_c s_c,k + a_s s_k`` on ``S`` (V),
    k = 0..N-1; ``n_v`` = N n with the actuator lag, else 0."""
    voltage_bounds: tuple[np.ndarray, np.ndarray]
    """((n_v,), (n_v,)) their bounds (V, relative to the hover voltage)."""
    voltage_slopes: tuple[np.ndarray, np.ndarray] | None
    """((n,), (n,)) ``(a_c, a_s)`` (V): the voltage's slopes in the command and in the rotor
    state of each rotor; ``None`` without the actuator lag."""
    free: np.ndarray
    """(7 N + n_v, nx + 6) the rows' parts that do not depend on ``S``: soft then voltage
    row values are ``[soft; voltage] @ S + free @ z[:nx + 6]``."""
    box: tuple[np.ndarray, np.ndarray]
    """((n,), (n,)) the healthy box on each command ``s_c,k`` (a rotor failure narrows it:
    ``LinearMpc.health``)."""

    @property
    def horizon(self) -> int:
        """Prediction steps ``N``."""
        return self.phi.shape[0] // self.a.shape[0]

    def split(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(x0 (nx,), d (6,), x_ref (N, nx), s_ref (N, n))`` of a step's vector ``z``:
        the measured state in heading coordinates, the disturbance estimate, the state
        references of ``x_1..x_N`` and the command references of ``s_c,0..s_c,N-1``."""
        nx, n, horizon = self.a.shape[0], self.b.shape[1], self.horizon
        end = nx + _N_DISTURBANCES
        x_ref = z[end : end + horizon * nx].reshape(horizon, nx)
        return z[:nx], z[nx:end], x_ref, z[end + horizon * nx :].reshape(horizon, n)

    def bounds(self, low: np.ndarray, high: np.ndarray, released: np.ndarray):
        """``(box low, box high, row low, row high)`` of ``S`` (N n,) and of the rows
        (7 N + n_v,) for a command box ``low``, ``high`` (n,): soft rows +-1 (relative),
        the voltage rows of the ``released`` (n,) bool rotors (failed ones) unbounded."""
        horizon, n_c = self.horizon, len(self.soft)
        row_low, row_high = [-np.ones(n_c)], [np.ones(n_c)]
        if len(self.voltage):
            free = np.tile(released, horizon)
            row_low.append(np.where(free, -np.inf, self.voltage_bounds[0]))
            row_high.append(np.where(free, np.inf, self.voltage_bounds[1]))
        box = (np.tile(low, horizon), np.tile(high, horizon))
        return (*box, np.concatenate(row_low), np.concatenate(row_high))


def condensed_qp(hover, config, stage, terminal, box) -> CondensedQp:
    """The :class:`CondensedQp` of the hover model ``hover`` (``LinearMpc.hover``) with
    ``config``'s horizon, soft limits and input weight, the ``stage`` and ``terminal`` state
    weights (nx, nx) and the command ``box`` ((n,), (n,))."""
    horizon, nx, n = config.horizon, hover.n_states, hover.n_inputs
    phi, gamma, psi = condense(hover.a, hover.b, hover.e, horizon)
    r = config.weights.input * np.eye(n)
    soft_matrix, soft_limits = config.soft_matrix(nx), config.soft_limits()
    soft_states = np.kron(np.eye(horizon), soft_matrix)
    # Soft rows relative to their limits, |c_j x_k| / limit_j <= 1 + sigma_k, with
    # one slack per step for its seven rows.
    soft_scale = 1.0 / np.tile(soft_limits, horizon)
    soft = soft_scale[:, None] * (soft_states @ gamma)
    free_states = np.hstack([phi, psi])
    free = [soft_scale[:, None] * (soft_states @ free_states)]
    if hover.lag is not None:
        voltage, voltage_bounds, voltage_free = _voltage_rows(hover, horizon, gamma, free_states)
        free.append(voltage_free)
    else:
        voltage = np.zeros((0, n * horizon))
        voltage_bounds = (np.zeros(0), np.zeros(0))
    gq, hessian = _weighted(gamma, stage, terminal, r)
    return CondensedQp(
        a=hover.a,
        b=hover.b,
        e=hover.e,
        phi=phi,
        gamma=gamma,
        psi=psi,
        stage_weight=stage,
        terminal_weight=terminal,
        input_weight=r,
        hessian=hessian,
        gradient=_gradient(gq, free_states, r, horizon),
        soft_matrix=soft_matrix,
        soft_limits=soft_limits,
        soft=soft,
        voltage=voltage,
        voltage_bounds=voltage_bounds,
        voltage_slopes=None if hover.lag is None else hover.lag.voltage_rows()[:2],
        free=np.ascontiguousarray(np.vstack(free)),
        box=box,
    )


def without_yaw(qp: CondensedQp) -> CondensedQp:
    """``qp`` with the yaw error out of the cost (the stage and terminal weights' yaw row
    and column zero): the QP where a rotor failure has taken the yaw authority."""
    stage, terminal = yaw_free_weights(qp.stage_weight, qp.terminal_weight)
    gq, hessian = _weighted(qp.gamma, stage, terminal, qp.input_weight)
    free_states = np.hstack([qp.phi, qp.psi])
    return dataclasses.replace(
        qp,
        stage_weight=stage,
        terminal_weight=terminal,
        hessian=hessian,
        gradient=_gradient(gq, free_states, qp.input_weight, qp.horizon),
    )


def yaw_free_weights(stage, terminal) -> tuple[np.ndarray, np.ndarray]:
    """Copies of the state weights ``stage`` and ``terminal`` (nx, nx) with the yaw row and
    column zero."""
    stage, terminal = stage.copy(), terminal.copy()
    stage[PSI, :] = stage[:, PSI] = terminal[PSI, :] = terminal[:, PSI] = 0.0
    return stage, terminal


def _weighted(gamma, stage, terminal, r):
    """``(Gamma^T Q_bar, Hessian)`` of the condensed cost for the state weights ``stage``
    and ``terminal`` (nx, nx) and the input weight ``r`` (n, n)."""
    horizon = gamma.shape[1] // r.shape[0]
    q_bar = scipy.linalg.block_diag(*([stage] * (horizon - 1) + [terminal]))
    gq = gamma.T @ q_bar
    return gq, gq @ gamma + np.kron(np.eye(horizon), r)


def _gradient(gq, free_states, r, horizon) -> np.ndarray:
    """``G`` of ``g = G z`` for ``z = [x0; d; x_ref; s_ref]``."""
    r_diag = np.tile(np.diag(r), horizon)
    return np.ascontiguousarray(np.hstack([gq @ free_states, -gq, -np.diag(r_diag)]))


def _voltage_rows(hover, horizon, gamma, free_states):
    """The voltage rows ``a_c s_c,k + a_s s_k``, k = 0..N-1, on ``S``, their bounds and
    their input-free parts on ``[x0, d]``: ``s_0`` is measured (the rotor entries of
    ``x0``), ``s_k`` (k >= 1) the rotor rows of the predicted ``x_k``."""
    nx, n = hover.n_states, hover.n_inputs
    a_c, a_s, low, high = hover.lag.voltage_rows()
    rotor = np.array(
        [nx * (k - 1) + N_BODY_STATES + i for k in range(1, horizon) for i in range(n)]
    )
    lagged = np.vstack([np.zeros((n, n * horizon)), gamma[rotor]])
    gain = np.tile(a_s, horizon)
    rows = np.kron(np.eye(horizon), np.diag(a_c)) + gain[:, None] * lagged
    measured = np.eye(n, nx + _N_DISTURBANCES, ROTOR_SPEEDS.start)
    lagged_free = np.vstack([measured, free_states[rotor]])
    bounds = (np.tile(low, horizon), np.tile(high, horizon))
    return rows, bounds, gain[:, None] * lagged_free
