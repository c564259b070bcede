"""Where the rotors are and what wrench each one can make (CONVENTIONS.md, "Rotors").

Pure functions of numbers or CasADi expressions (SX or MX).
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca

__all__ = ["allocation_matrix", "rotor_position"]


def rotor_position(arm, angle, height=0.0):
    """Rotor hub position in body (FRD) axes (m), a 3 x 1 CasADi column.

    Parameters
    ----------
    arm : scalar, m
        Distance from the centre of mass in the b1-b2 plane.
    angle : scalar, rad
        Arm angle from b1 towards b2 (clockwise seen from above).
    height : scalar, m
        Height above the centre of mass; body z points down, so ``z = -height``.
    """
    return ca.vertcat(arm * ca.cos(angle), arm * ca.sin(angle), -height)


def allocation_matrix(positions: Sequence, k_thrust: Sequence, k_torque: Sequence, spin: Sequence):
    """The 4 x n matrix ``A`` with ``[T_total, M_x, M_y, M_z] = A @ Omega^2``.

    Row 0 is the total upward thrust (N), rows 1-3 the body moments (N m):
    ``M_x = -y_i T_i``, ``M_y = +x_i T_i``, ``M_z = -spin_i Q_i``; this is
    ``r_i x [0, 0, -T_i]`` plus the reaction torque, for any rotor height.

    Parameters
    ----------
    positions : n items of (3,), m
        Rotor positions in body axes (see :func:`rotor_position`).
    k_thrust, k_torque : n items, N/(rad/s)^2 and N m/(rad/s)^2
    spin : n items of +1 (cw seen from above) or -1 (ccw)
    """
    columns = []
    for position, kt, kq, s in zip(positions, k_thrust, k_torque, spin, strict=True):
        position = ca.vertcat(*[position[k] for k in range(3)])
        columns.append(ca.vertcat(kt, -kt * position[1], kt * position[0], -s * kq))
    return ca.horzcat(*columns)
