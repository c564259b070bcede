"""Drag-aware feed-forward of the cascaded PID, from the model's own CasADi expressions.

After Faessler, Franchi & Scaramuzza, "Differential flatness of quadrotor dynamics subject
to rotor drag for accurate tracking of high-speed trajectories", RA-L 3(2), 2018: along a
reference velocity the airframe feels body drag and the rotors' H-force, so the thrust
must give the wanted acceleration *minus* the drag acceleration, and the attitude is
that of the resulting thrust direction.

The drag is whatever :meth:`Model.wrench_param` puts into the body force besides the
rotor thrusts (so body drag, rotor drag and any force a later model adds), evaluated at
the reference velocity, the attitude of the thrust direction, zero body rates, no wind
(the controller cannot know it), and rotor speeds that share the thrust as the
allocation does at zero moment (``Omega^2 = A^+ [T, 0, 0, 0]``). Drag depends on the
attitude and the thrust, which depend on the drag: a fixed point, solved by
:data:`NEWTON_STEPS` Newton steps with the exact 3 x 3 Jacobian after one substitution
(plain substitution gains only one digit per step at 8 m/s on the hummingbird, whose
H-force grows with the rotor speed and so with the thrust). The whole feed-forward adds
about 17 % to the instructions of one closed-loop period (Crazyflie: 11,425 -> 13,422).

Where it stops holding: the body rates' share of the rotors' air speed
(``omega x r_i``), wind, and the moments of the drag (left to the rate integrators).
"""

from __future__ import annotations

import casadi as ca

from rotoropt.physics._frames import rot_z, rotation_body_from_inertial

__all__ = ["NEWTON_STEPS", "attitude_for_acceleration", "drag_feedforward"]

NEWTON_STEPS = 2
"""Newton steps on the drag-attitude fixed point after one substitution from the drag-free
answer: the attitude is within 1e-7 rad of the trim's at 8 m/s on the hummingbird
(``tests/test_pid.py``); one step fewer leaves 5e-4 rad there."""


def attitude_for_acceleration(acc, psi, gravity):
    """Roll and pitch (rad) whose thrust direction gives the NED acceleration ``acc``
    (m/s^2, thrust and gravity only) at yaw ``psi``: exact inversion in the heading frame."""
    heading = rot_z(psi) @ (acc - ca.vertcat(0, 0, gravity))  # specific force of the thrust
    phi = ca.atan2(heading[1], ca.sqrt(heading[0] ** 2 + heading[2] ** 2))
    theta = ca.atan2(-heading[0], -heading[2])
    return phi, theta


def drag_feedforward(model) -> ca.Function:
    """The drag acceleration along a reference, as a CasADi Function of the model.

    ``(velocity[3], acceleration[3], psi, p, velocity_rate[3]) -> (drag[3],
    thrust_acceleration[3], attitude[2], thrust, drag_rate[3])``

    Parameters (of the Function)
    ----------------------------
    velocity : (3,) m/s, NED
        Reference ground velocity (the air is taken at rest).
    acceleration : (3,) m/s^2, NED
        Wanted acceleration of the vehicle.
    psi : rad
        Yaw.
    p : (n_p,)
        Model parameter vector (the controller's model).
    velocity_rate : (3,) m/s^2, NED
        Rate of change of ``velocity`` (the reference acceleration).

    Returns (of the Function)
    -------------------------
    drag : (3,) m/s^2, NED
        Non-thrust force over mass at the fixed point.
    thrust_acceleration : (3,) m/s^2, NED
        ``acceleration - drag``: what thrust and gravity alone must give.
    attitude : (2,) rad
        Roll and pitch of that thrust direction at ``psi``.
    thrust : N
        Total thrust ``m |thrust_acceleration - g e3|``.
    drag_rate : (3,) m/s^3, NED
        Directional derivative of ``drag`` with respect to ``velocity`` along
        ``velocity_rate`` (through the whole fixed point).
    """
    return model.derived("drag_feedforward", lambda: _build(model))


def _build(model) -> ca.Function:
    sym = model.symbol
    velocity, wanted = sym.sym("velocity", 3), sym.sym("acceleration", 3)
    velocity_rate = sym.sym("velocity_rate", 3)
    psi = sym.sym("psi")
    p = sym.sym("p", len(model.parameters.names))
    params = model.parameters.unpack(p)
    mass, gravity = params.mass, params.gravity
    allocation = model.allocation_param(p)
    # Omega^2 per newton of collective thrust at zero moment: the minimum-norm share.
    share = allocation.T @ ca.solve(allocation @ allocation.T, ca.DM([1, 0, 0, 0]))
    zero, e3 = ca.DM.zeros(3, 1), ca.DM([0, 0, 1])
    guess = sym.sym("guess", 3)  # thrust acceleration at which the drag is taken

    phi, theta = attitude_for_acceleration(guess, psi, gravity)
    thrust = mass * ca.norm_2(guess - gravity * e3)
    omega = ca.sqrt(ca.fmax(share * thrust, 0) + 1e-12)
    r_nb = rotation_body_from_inertial(phi, theta, psi)
    state = ca.vertcat(zero, r_nb @ velocity, phi, theta, psi, zero)
    force, _, rotor_thrust, _ = model.wrench_param(state, omega, zero, p)
    drag_at = ca.Function(
        "drag_at",
        [guess, velocity, psi, p],
        [r_nb.T @ (force + ca.sum1(rotor_thrust) * e3) / mass],
    )
    residual = guess + drag_at(guess, velocity, psi, p) - wanted
    jacobian = ca.jacobian(residual, guess)
    # Implicit-function theorem: along the reference the fixed point moves by
    # d(acc) = -J^-1 d(drag_at)/dv . velocity_rate, and drag = wanted - acc.
    rate = ca.solve(jacobian, ca.jtimes(residual, velocity, velocity_rate))
    newton = ca.Function(
        "newton_step",
        [guess, velocity, wanted, psi, p, velocity_rate],
        [guess - ca.solve(jacobian, residual), rate],
    )
    # One substitution from the drag-free answer, then Newton (quadratic) from there.
    acc = wanted - drag_at(wanted, velocity, psi, p)
    for _ in range(NEWTON_STEPS):
        acc, drag_rate = newton(acc, velocity, wanted, psi, p, velocity_rate)
    drag = wanted - acc
    phi, theta = attitude_for_acceleration(acc, psi, gravity)
    thrust = mass * ca.norm_2(acc - gravity * e3)
    return ca.Function(
        "drag_feedforward",
        [velocity, wanted, psi, p, velocity_rate],
        [drag, acc, ca.vertcat(phi, theta), thrust, drag_rate],
        ["velocity", "acceleration", "psi", "p", "velocity_rate"],
        ["drag", "thrust_acceleration", "attitude", "thrust", "drag_rate"],
    )
