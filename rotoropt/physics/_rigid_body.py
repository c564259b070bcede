"""Rigid-body equations of motion (CONVENTIONS.md, "Equations of motion").

Twelve states ``[x, y, z, u, v, w, phi, theta, psi, p, q, r]``: NED position,
body velocity, ZYX Euler angles and body rates. Gravity is added here, along
+z of the inertial frame (down); ``force`` and ``moment`` are everything else.
"""

from __future__ import annotations

import casadi as ca

from rotoropt.physics._frames import euler_rates_matrix, rotation_body_from_inertial

__all__ = [
    "ATTITUDE",
    "N_BODY_STATES",
    "PHI",
    "POSITION",
    "PSI",
    "RATES",
    "ROTOR_SPEEDS",
    "STATE_NAMES",
    "STATE_UNITS",
    "THETA",
    "VELOCITY",
    "rigid_body_derivative",
]

STATE_NAMES = ("x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r")
STATE_UNITS = ("m", "m", "m", "m/s", "m/s", "m/s", "rad", "rad", "rad", "rad/s", "rad/s", "rad/s")

# The state layout by name, so that code says x[THETA] rather than x[7].
N_BODY_STATES = len(STATE_NAMES)
"""Rigid-body states; with the motors, the rotor speeds follow them."""
POSITION = slice(0, 3)
"""``x, y, z``: NED position (m)."""
VELOCITY = slice(3, 6)
"""``u, v, w``: body-frame velocity (m/s)."""
ATTITUDE = slice(6, 9)
"""``phi, theta, psi``: ZYX Euler angles (rad)."""
RATES = slice(9, 12)
"""``p, q, r``: body rates (rad/s)."""
PHI, THETA, PSI = 6, 7, 8
"""Roll, pitch and yaw (rad)."""
ROTOR_SPEEDS = slice(N_BODY_STATES, None)
"""The rotor speeds (rad/s) of a state with motors, after the rigid body."""


def rigid_body_derivative(state, force, moment, mass, inertia, gravity, rotor_momentum=None):
    """Time derivative of the 12-entry rigid-body state.

    ``I omega_dot = M - omega x (I omega + h)``, with ``h`` the angular momentum of the
    rotors relative to the airframe (CONVENTIONS.md, "Rotor inertia"); ``h = 0`` gives
    the plain rigid body.

    Parameters
    ----------
    state : (12,) expression
        ``[x, y, z, u, v, w, phi, theta, psi, p, q, r]`` in m, m/s, rad, rad/s.
    force, moment : (3,) expressions, N and N m
        Aerodynamic and propulsive force and moment in body axes, gravity excluded.
    mass : scalar, kg
    inertia : (3, 3) expression, kg m^2
    gravity : scalar, m/s^2
    rotor_momentum : (3,) expression, N m s, optional
        ``sum_i spin_i J_i Omega_i b3`` in body axes; omitted means zero.

    Returns
    -------
    (12, 1) CasADi expression
    """
    velocity = state[VELOCITY]
    phi, theta, psi = state[6], state[7], state[8]
    rates = state[RATES]
    r_nb = rotation_body_from_inertial(phi, theta, psi)
    position_dot = r_nb.T @ velocity
    velocity_dot = force / mass + r_nb @ ca.vertcat(0, 0, gravity) - ca.cross(rates, velocity)
    euler_dot = euler_rates_matrix(phi, theta) @ rates
    momentum = inertia @ rates if rotor_momentum is None else inertia @ rates + rotor_momentum
    rates_dot = ca.solve(inertia, moment - ca.cross(rates, momentum))
    return ca.vertcat(position_dot, velocity_dot, euler_dot, rates_dot)
