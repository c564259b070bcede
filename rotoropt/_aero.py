"""Aerodynamic forces beyond rotor thrust: body drag and rotor drag (H-force).

Both are off (zero coefficients) unless the vehicle file's ``[aero]`` table sets them.
Air-relative velocities are in body axes: ``v_air = v - R_nb wind_n``.
"""

from __future__ import annotations

import casadi as ca

__all__ = ["body_drag", "rotor_drag"]

# |v| is not differentiable at v = 0; a 1 mm/s floor keeps the Jacobian finite at hover
# and changes the drag force by less than c * 1e-3 * |v| (below 1e-6 N for real vehicles).
_SPEED_FLOOR = 1e-3


def _smooth_norm(vector):
    return ca.sqrt(ca.sumsqr(vector) + _SPEED_FLOOR**2) - _SPEED_FLOOR


def body_drag(air_velocity, coefficients):
    """Quadratic body drag ``-|v_air| diag(c) v_air`` (N), body axes.

    Parameters
    ----------
    air_velocity : (3,) expression, m/s
        Velocity of the body relative to the air, body axes.
    coefficients : (3,) expression, N/(m/s)^2
        ``[c_x, c_y, c_z]``.
    """
    return -_smooth_norm(air_velocity) * (coefficients * air_velocity)


def rotor_drag(local_air_velocity, speed, k_h):
    """Rotor H-force ``-Omega k_h [v_x, v_y, 0]`` (N) at one rotor, body axes.

    Parameters
    ----------
    local_air_velocity : (3,) expression, m/s
        Air-relative velocity of the rotor hub, ``v_air + omega x r_i``, body axes.
    speed : scalar, rad/s
        Rotor speed.
    k_h : scalar, N s/m per rad/s
    """
    return -speed * k_h * ca.vertcat(local_air_velocity[0], local_air_velocity[1], 0)
