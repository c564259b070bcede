"""Aerodynamic forces beyond rotor thrust: body drag and rotor drag (H-force).

Both are off (zero coefficients) unless the vehicle file's ``[aero]`` table sets them.
Air-relative velocities are in body axes: ``v_air = v - R_nb wind_n``.
"""

from __future__ import annotations

import casadi as ca

__all__ = ["body_drag", "magnitude", "rotor_drag"]


def magnitude(vector):
    """``|vector|``, exact, with a finite derivative (0) at the zero vector.

    ``sqrt(v . v)`` alone has the derivative ``v / |v|``, which CasADi's AD evaluates at
    ``v = 0`` as ``inf * 0 = NaN``. Both branches of the guard are finite: where
    ``v . v = 0`` the square root is taken of 1 and the result replaced by 0, so neither
    the value nor any derivative sees ``sqrt(0)``. Elsewhere it is ``sqrt(v . v)`` as is.
    The derivative at 0 is then 0 (a subgradient of the cone ``|v|``); in ``|v| v`` that
    is the true Jacobian, which vanishes there.
    """
    square = ca.sumsqr(vector)
    moving = square > 0
    return ca.if_else(moving, ca.sqrt(ca.if_else(moving, square, 1)), 0)


def body_drag(air_velocity, coefficients):
    """Quadratic body drag ``-|v_air| diag(c) v_air`` (N), body axes.

    Exact for every ``v_air`` (to rounding). Its Jacobian,
    ``-(|v| diag(c) + diag(c) v v^T / |v|)``, is exact for ``v_air != 0`` and 0 at
    ``v_air = 0`` (its limit there), so trims and linearisations at hover stay finite.

    Parameters
    ----------
    air_velocity : (3,) expression, m/s
        Velocity of the body relative to the air, body axes.
    coefficients : (3,) expression, N/(m/s)^2
        ``[c_x, c_y, c_z]``.
    """
    return -magnitude(air_velocity) * (coefficients * air_velocity)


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
