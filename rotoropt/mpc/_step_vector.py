"""The linear MPC's per-step data: the disturbance update and the references, one call.

Each control step the condensed QP (:class:`~rotoropt.mpc.CondensedQp`) needs only the
vector ``z = [x0, d, x_ref[1..N], s_ref[0..N-1]]``: the measured state in heading
coordinates, the disturbance estimate (updated from the last one-step prediction error),
and the state and command references. One CasADi Function (compiled when a compiler is
present) forms it from the measurement and the reference rows.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from rotoropt.model import N_BODY_STATES, PHI, PSI, RATES, THETA, VELOCITY
from rotoropt.mpc._config import DISTURBANCE_ROWS, heading_state
from rotoropt.mpc._ltv import heading_step
from rotoropt.physics._frames import rot_z, rotation_inertial_from_body, wrap_angle
from rotoropt.references import REFERENCE_FIELDS

__all__ = ["step_vector_function"]

_REFERENCE_COLUMNS = len(REFERENCE_FIELDS)
# The horizontal (north, east) and the down entries of the position.
_HORIZONTAL, _DOWN = slice(0, 2), 2


def step_vector_function(model, hover, horizon: int, linearisation: str, used) -> ca.Function:
    """``(state, rotors, rows, x_prev, s_prev, psi_prev, p_prev, d, alpha, measured,
    feedforward, offset, pinned, low, high) -> (z, z_used)``.

    Parameters
    ----------
    model : Model
    hover : HoverModel
        The linear MPC's prediction model (with or without the actuator lag).
    horizon : int
        ``N``.
    linearisation : {"hover", "plan"}
        Which model's one-step prediction the disturbance estimate compares with.
    used : (m,) int array
        The entries of ``z`` the gradient uses: the second output.

    Notes
    -----
    Inputs: the measured 12-state; ``rotors`` (n,), the measured rotor speeds (rad/s) when
    ``measured`` is 1, else the last command ``s``; the reference rows ((N + 1) 11,), the
    previous step's ``x0`` and applied command, yaw (rad) and position (3,) m, the
    disturbance estimate (6,) and its filter gain ``alpha``; the last five, the rotor
    health (the arrays of ``LinearMpc.health``, its box last), change only with it. The
    initial rotor states are ``rotors`` as relative speed-squared deviations (the same
    operations as :func:`~rotoropt.mpc._hover.measured_rotor_states`, so the same bits),
    clipped into the box; they and their references are in ``z`` with ``actuator_lag``.
    """
    n, nx, n_d = hover.n_inputs, hover.n_states, len(DISTURBANCE_ROWS)
    sym = ca.SX
    state, rotors = sym.sym("state", N_BODY_STATES), sym.sym("rotors", n)
    is_measured, low, high = sym.sym("measured"), sym.sym("low", n), sym.sym("high", n)
    relative = (rotors / ca.DM(hover.omega_hover)) ** 2 - 1.0
    s_meas = ca.fmin(ca.fmax(ca.if_else(is_measured, relative, rotors), low), high)
    rows_flat = sym.sym("rows", _REFERENCE_COLUMNS * (horizon + 1))
    x_prev, s_prev = sym.sym("x_prev", nx), sym.sym("s_prev", n)
    psi_prev, p_prev = sym.sym("psi_prev"), sym.sym("p_prev", 3)
    d, alpha = sym.sym("d", n_d), sym.sym("alpha")
    health = (sym.sym("feedforward", 2 + n, n_d), sym.sym("offset", n_d), sym.sym("pinned", n))
    measured = _measured(state, s_meas, nx, psi_prev, p_prev)
    predicted = _prediction(model, hover, linearisation, x_prev, s_prev, d)
    innovation = (measured - predicted)[list(DISTURBANCE_ROWS)]
    if linearisation == "plan":
        # d acts on the body axes (Model.dynamics' velocity rows), the state's velocity
        # is inertial in the heading frame: compare the body velocities. At hover the
        # two agree; at 31 deg of tilt the heading-frame innovation put the estimate on
        # the wrong axes and left 0.17 m/s^2 of it on the fast circle.
        body = rotation_inertial_from_body(predicted[PHI], predicted[THETA], predicted[PSI]).T
        innovation[0:3] = state[VELOCITY] - body @ predicted[VELOCITY]
    gain = ca.DM(np.linalg.pinv(hover.e[list(DISTURBANCE_ROWS)]))
    d_new = d + alpha * gain @ innovation
    rows = ca.reshape(rows_flat, _REFERENCE_COLUMNS, horizon + 1).T
    x0, x_ref, s_ref = hover.targets_expr(state, rows, d_new, health)
    if nx > N_BODY_STATES:
        x0, x_ref = ca.vertcat(x0, s_meas), ca.horzcat(x_ref, s_ref)
    stacked = ca.vertcat(x0, d_new, ca.vec(x_ref[1:, :].T), ca.vec(s_ref[:-1, :].T))
    names = ["state", "rotors", "rows", "x_prev", "s_prev", "psi_prev", "p_prev", "d", "alpha"]
    names += ["measured", "feedforward", "offset", "pinned", "low", "high"]
    inputs = [state, rotors, rows_flat, x_prev, s_prev, psi_prev, p_prev, d, alpha, is_measured]
    inputs += [*health, low, high]
    z_used = stacked[[int(i) for i in used]]
    return ca.Function("lmpc_prepare", inputs, [stacked, z_used], names, ["z", "z_used"])


def _measured(state, s_meas, nx, psi_prev, p_prev):
    """The measured state in the previous step's heading coordinates (position and yaw
    relative to that step's), the rotor states last with the actuator lag."""
    now = heading_state(state)
    rotors = [s_meas] if nx > N_BODY_STATES else []
    return ca.vertcat(
        rot_z(psi_prev)[:2, :2] @ (state[_HORIZONTAL] - p_prev[_HORIZONTAL]),
        state[_DOWN] - p_prev[_DOWN],
        now[VELOCITY.start : PSI],
        wrap_angle(state[PSI] - psi_prev),
        now[RATES],
        *rotors,
    )


def _prediction(model, hover, linearisation, x_prev, s_prev, d):
    """The one-step prediction from the previous step: the model's own step in heading
    coordinates (as the plan predicts) or the hover model's."""
    if linearisation == "plan":
        return heading_step(model, hover, hover.dt)(x_prev, s_prev, d)
    return ca.DM(hover.a) @ x_prev + ca.DM(hover.b) @ s_prev + ca.DM(hover.e) @ d
