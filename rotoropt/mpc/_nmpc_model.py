"""The nonlinear MPC's prediction model: the lagged-rotor step, state error, soft rows.

The prediction model is the plant's :class:`~rotoropt.Model` with one documented
simplification (:func:`prediction_model`): momentum-theory rotors solve Glauert's inflow
equation by its closed-form start only (:data:`PREDICTION_INFLOW_STEPS` Newton steps instead
of the plant's :data:`rotoropt.physics._inflow.NEWTON_STEPS`). The inflow enters only the rotor
torque, so thrust, drag, inertia and the rotor lag are the plant's, and the hover trim and
linearisation are the same. The start is exact in hover and axial climb, within 0.01
``v_h`` (the hover induced velocity, 4.3 m/s on the Crazyflie) in axial descent down to
0.79 ``v_h``, and low by up to 0.02 ``v_h`` at in-plane speeds of 0.3 ``v_h`` and 0.08 ``v_h``
near ``v_h``. On the torque that is within 0.5 % of the hover torque on the Crazyflie and
2.5 % on the hummingbird for climbs, descents to 3 m/s (the MPC's soft limit) and forward
flight to 10 m/s, where the quadratic torque ``k_torque Omega^2`` would be 4 and 21 % off
(``tests/test_nmpc_model.py``). It stops holding in fast axial descent, where the plant's
empirical closure of the vortex-ring state takes over: 0.05 ``v_h`` off at a descent of 1.2
``v_h``, and beyond 1.8 ``v_h`` (into the windmill-brake state) the start stays on the
climb branch, 2 ``v_h`` off at 2.2 ``v_h`` and 3 ``v_h`` at 3 ``v_h``. The eight Newton
steps made the stage Jacobians eight times dearer (``docs/mpc.md``, "Solve times").
"""

from __future__ import annotations

import casadi as ca

from rotoropt.model._integrators import RK4, ButcherTableau, explicit_rk_step
from rotoropt.model._model import Model
from rotoropt.physics._frames import rot_z, rotation_inertial_from_body, wrap_angle
from rotoropt.physics._rigid_body import (
    ATTITUDE,
    N_BODY_STATES,
    PHI,
    POSITION,
    PSI,
    RATES,
    ROTOR_SPEEDS,
    THETA,
    VELOCITY,
)

__all__ = [
    "FLOOR",
    "LAG_SUBSTEPS",
    "PREDICTION_INFLOW_STEPS",
    "PREDICTION_LAG_SUBSTEPS",
    "PREDICTION_TABLEAU",
    "lag_step",
    "prediction_model",
    "prediction_step",
    "reference_function",
    "soft_quantities",
    "state_error",
]

# Floor of 1 + s under the square root Omega = Omega_h sqrt(1 + s): 1 % of hover speed.
FLOOR = 1e-4
# RK4 substeps of the rigid body under the lagged rotors: at 50 Hz the lag decays by
# e^-3 within a step (Crazyflie), and RK4's quadrature of that transient is 2 % off with
# one substep, 0.2 % with two (the LTV's default, whose Jacobians are checked against the
# hover model to 0.3 %).
LAG_SUBSTEPS = 2
PREDICTION_LAG_SUBSTEPS = 1
"""Substeps of the NMPC's prediction model: one RK4 step (:data:`PREDICTION_TABLEAU`).
Simpson's rule integrates the held command's lag transient within the step to 2 % of its
thrust impulse (the disturbance estimate takes up what is left). Against two RK4
substeps (the LTV's :data:`LAG_SUBSTEPS`) the closed loop tracks the same: Crazyflie
circle 0.1192 against 0.1193 mm, fast circle 2.220 against 2.221 mm, hexacopter rotor
failure 1.64 against 1.63 mm, the comparison's figure-eight beyond the tilt limit 327.6
against 321.0 mm. Kutta's third-order method (the same nodes and weights in time) gave
the same on the first three but 655 mm on the figure-eight: with command changes of 40-50
% of hover thrust per rotor in one step its one-step velocity error is 22 % of the move
(one RK4 step 13 %, two substeps 1 %), and the saturated RTI then stops short. The stage
Jacobians take about 0.6 times the operations of two RK4 substeps (``docs/mpc.md``,
"Solve times"); the one-step prediction error is checked against a fine integration in
``tests/test_nmpc_model.py``, for a small and a large command change."""
PREDICTION_TABLEAU = RK4
PREDICTION_INFLOW_STEPS = 0
"""Newton steps on Glauert's equation in the prediction model (module notes)."""


def prediction_model(model: Model, steps: int = PREDICTION_INFLOW_STEPS) -> Model:
    """The NMPC's prediction model of the plant ``model``: the same vehicle with ``steps``
    inflow Newton steps (``model`` itself when no rotor follows momentum theory or it
    already uses that many); built once per model."""
    if not model.momentum_rotors or model.inflow_steps == steps:
        return model
    return model.derived(
        f"nmpc prediction model, {steps} inflow steps",
        lambda: Model(model.vehicle, rotor_inertia=model.rotor_inertia, inflow_steps=steps),
    )


def lag_step(model, hover, dt: float, sym, substeps: int = LAG_SUBSTEPS,
             tableau: ButcherTableau = RK4) -> ca.Function:  # fmt: skip
    """``F(x[12 + n], s_c, d) -> x_next`` with the rotor states of the lag exact.

    Under a held command the lag gives ``s(t) = s_c + (s_k - s_c) exp(-t / tau_cl)``;
    an explicit Runge-Kutta method integrates the 12 rigid-body states with that ``s(t)``
    and its rotor acceleration ``(Omega_h / 2) ds/dt`` (:attr:`Model.dynamics_accel`, the
    spin-up reaction with rotor inertia; time is an extra state), so the fast rotor pole
    is not integrated explicitly (``substeps`` steps of ``tableau``). ``hover`` is the
    :class:`~rotoropt.mpc._config.HoverModel` with its lag; ``sym`` is ``ca.SX`` or
    ``ca.MX``.
    """
    n = model.n_rotors
    tau = ca.DM(hover.lag.time_constant)
    x, elapsed = sym.sym("x", N_BODY_STATES), sym.sym("t")
    s_k, s_c, d = sym.sym("s_k", n), sym.sym("s_c", n), sym.sym("d", 6)
    rotor = s_c + (s_k - s_c) * ca.exp(-elapsed / tau)
    # The floor keeps the square root (and its derivative) finite for any QP iterate.
    omega = hover.omega_hover * ca.sqrt(ca.fmax(1 + rotor, FLOOR))
    # The rotors' acceleration reacts on the airframe (rotor inertia). The lag is the hover
    # linearisation of the speed loop, so its acceleration is too: dOmega/dt = (Omega_h / 2)
    # ds/dt, as in the LMPC. (d sqrt(1 + s)/dt would grow without bound as a rotor nears
    # zero speed and hand the MPC a yaw actuator no motor has.)
    omega_dot = ca.DM(hover.omega_hover / 2.0) * ca.jacobian(rotor, elapsed)
    xdot = model.dynamics_accel(x, omega, omega_dot) + ca.DM(hover.inject[:N_BODY_STATES]) @ d
    f = ca.Function("nmpc_f", [ca.vertcat(x, elapsed), s_k, s_c, d], [ca.vertcat(xdot, 1)])
    body = explicit_rk_step(f, dt, tableau, substeps=substeps)
    full, command = sym.sym("x", N_BODY_STATES + n), sym.sym("s", n)
    moved = body(ca.vertcat(full[:N_BODY_STATES], 0), full[ROTOR_SPEEDS], command, d)[
        :N_BODY_STATES
    ]
    settled = command + (full[ROTOR_SPEEDS] - command) * ca.exp(-dt / tau)
    return ca.Function(
        "nmpc_step", [full, command, d], [ca.vertcat(moved, settled)], ["x", "s", "d"], ["xf"]
    )


def state_error(x, ref):
    """State error in the reference's heading frame (12,): position, inertial velocity,
    attitude, rates. ``ref`` = (position, NED velocity, roll, pitch, yaw, rates), then
    the rotor states with the actuator lag (their errors appended)."""
    rot = rot_z(ref[PSI])
    velocity = rotation_inertial_from_body(x[PHI], x[THETA], x[PSI]) @ x[VELOCITY]
    error = [
        rot @ (x[POSITION] - ref[POSITION]),
        rot @ (velocity - ref[VELOCITY]),
        x[ATTITUDE] - ref[ATTITUDE],
        x[RATES] - ref[RATES],
    ]
    if ref.numel() > N_BODY_STATES:
        error.append(x[ROTOR_SPEEDS] - ref[ROTOR_SPEEDS])
    return ca.vertcat(*error)


def soft_quantities(x, faces):
    """The soft-limited quantities (7,), as in :class:`LinearMpc`: the tilt faces
    ``faces`` (4, 2) on roll and pitch (:meth:`MpcConfig.tilt_faces`) and the inertial
    velocity in the heading frame."""
    heading = rotation_inertial_from_body(x[6], x[7], 0) @ x[VELOCITY]
    return ca.vertcat(ca.DM(faces) @ x[6:8], heading)


def prediction_step(predictor: Model, hover, dt: float, sym) -> ca.Function:
    """``F(x, s_c, d) -> x_next``: the NMPC's one-step prediction with ``predictor``
    (:func:`prediction_model`). With the actuator lag, :func:`lag_step` with
    :data:`PREDICTION_LAG_SUBSTEPS` and :data:`PREDICTION_TABLEAU`; without it, one RK4 step
    at the commanded speeds ``Omega_h sqrt(max(1 + s_c, FLOOR))``. ``d`` (6,) is the
    acceleration disturbance on the velocity and rate rows (``hover.inject``)."""
    if hover.lag is not None:
        return lag_step(predictor, hover, dt, sym, PREDICTION_LAG_SUBSTEPS, PREDICTION_TABLEAU)
    n = predictor.n_rotors
    x, s, d = sym.sym("x", N_BODY_STATES), sym.sym("s", n), sym.sym("d", 6)
    omega = hover.omega_hover * ca.sqrt(ca.fmax(1 + s, FLOOR))
    xdot = predictor.dynamics(x, omega) + ca.DM(hover.inject) @ d
    f = ca.Function("nmpc_f", [x, s, d], [xdot], ["x", "s", "d"], ["xdot"])
    return explicit_rk_step(f, dt, RK4)


def reference_function(hover, horizon: int, n_rotors: int) -> ca.Function:
    """The NMPC's references: ``(state, s_meas, rows, d, feedforward, offset, pinned) ->
    (x0, x_ref, s_ref)`` for a :class:`~rotoropt.mpc._config.HoverModel` ``hover``, with
    positions relative to the vehicle and the yaw unwrapped near the measured one (the
    last three inputs: the rotor health, see :mod:`rotoropt.mpc._health`)."""
    state, d = ca.SX.sym("state", N_BODY_STATES), ca.SX.sym("d", 6)
    s_meas = ca.SX.sym("s_meas", n_rotors)
    flat = ca.SX.sym("rows", 11 * (horizon + 1))
    rows = ca.reshape(flat, 11, horizon + 1).T
    psi = state[8]
    yaw = [psi + wrap_angle(rows[0, 9] - psi)]
    for k in range(1, horizon + 1):
        yaw.append(yaw[-1] + wrap_angle(rows[k, 9] - rows[k - 1, 9]))
    velocity, accel = [], []
    for k in range(horizon + 1):
        rot = rot_z(yaw[k])
        velocity.append((rot @ rows[k, 3:6].T).T)
        accel.append((rot @ rows[k, 6:9].T).T)
    health = (
        ca.SX.sym("feedforward", 2 + n_rotors, 6),
        ca.SX.sym("offset", 6),
        ca.SX.sym("pinned", n_rotors),
    )
    attitude, rates, inputs = hover.feedforward_expr(
        ca.vertcat(*velocity), ca.vertcat(*accel), d, health
    )
    position = rows[:, 0:3] - ca.repmat(state[0:3].T, horizon + 1, 1)
    x_ref = ca.horzcat(position, rows[:, 3:6], attitude, ca.vertcat(*yaw), rates, rows[:, 10])
    x0 = ca.vertcat(ca.DM.zeros(3, 1), state[3:N_BODY_STATES])
    if hover.lag is not None:
        x0, x_ref = ca.vertcat(x0, s_meas), ca.horzcat(x_ref, inputs)
    outputs = [x0, ca.vec(x_ref.T), ca.vec(inputs[:-1, :].T)]
    names = (
        ["state", "s_meas", "rows", "d", "feedforward", "offset", "pinned"],
        ["x0", "x_ref", "s_ref"],
    )
    inputs = [state, s_meas, flat, d, *health]
    return ca.Function("nmpc_references", inputs, outputs, *names)
