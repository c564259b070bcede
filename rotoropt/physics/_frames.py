"""Frames and attitude kinematics (CONVENTIONS.md, "Frames").

NED inertial frame ``n``, FRD body frame ``b``, ZYX (yaw-pitch-roll) Euler angles.
All functions take numbers or CasADi expressions (SX or MX) and return CasADi
expressions, so that the same code serves simulation, trim and optimisation.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

__all__ = [
    "GIMBAL_MARGIN",
    "euler_rates_matrix",
    "rot_x",
    "rot_y",
    "rot_z",
    "rotation_body_from_inertial",
    "rotation_inertial_from_body",
    "skew",
    "wrap_angle",
]


GIMBAL_MARGIN = math.radians(0.5)
"""How close to ``|theta| = pi/2`` (rad) a state may come: the ZYX Euler angles are
singular there (gimbal lock), so runs stop and trims are refused within this margin."""


def rot_x(angle):
    """Frame rotation about x by ``angle`` (rad): maps components in the old frame to the new."""
    c, s = ca.cos(angle), ca.sin(angle)
    return ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, c, s), ca.horzcat(0, -s, c))


def rot_y(angle):
    """Frame rotation about y by ``angle`` (rad)."""
    c, s = ca.cos(angle), ca.sin(angle)
    return ca.vertcat(ca.horzcat(c, 0, -s), ca.horzcat(0, 1, 0), ca.horzcat(s, 0, c))


def rot_z(angle):
    """Frame rotation about z by ``angle`` (rad)."""
    c, s = ca.cos(angle), ca.sin(angle)
    return ca.vertcat(ca.horzcat(c, s, 0), ca.horzcat(-s, c, 0), ca.horzcat(0, 0, 1))


def rotation_body_from_inertial(phi, theta, psi):
    """``R_nb = Rx(phi) Ry(theta) Rz(psi)``: ``v_b = R_nb v_n`` (3 x 3)."""
    return rot_x(phi) @ rot_y(theta) @ rot_z(psi)


def rotation_inertial_from_body(phi, theta, psi):
    """``R_bn = R_nb.T``: ``v_n = R_bn v_b`` (3 x 3)."""
    return rotation_body_from_inertial(phi, theta, psi).T


def euler_rates_matrix(phi, theta):
    """``W(phi, theta)`` with ``[phi_dot, theta_dot, psi_dot] = W [p, q, r]``.

    Singular at ``theta = +-pi/2`` (gimbal lock); callers that evaluate it
    numerically must check the pitch angle first.
    """
    sp, cp = ca.sin(phi), ca.cos(phi)
    tt, ct = ca.tan(theta), ca.cos(theta)
    return ca.vertcat(
        ca.horzcat(1, sp * tt, cp * tt),
        ca.horzcat(0, cp, -sp),
        ca.horzcat(0, sp / ct, cp / ct),
    )


def skew(vector):
    """Cross-product matrix: ``skew(a) @ b == a x b`` (3 x 3)."""
    a = ca.vertcat(*[vector[k] for k in range(3)])
    return ca.vertcat(
        ca.horzcat(0, -a[2], a[1]),
        ca.horzcat(a[2], 0, -a[0]),
        ca.horzcat(-a[1], a[0], 0),
    )


def wrap_angle(angle):
    """``angle`` (rad) wrapped to ``(-pi, pi]``, the one angle wrap of rotoropt.

    ``angle + 2 pi floor((pi - angle) / (2 pi))``: an angle already inside is returned
    unchanged, bit for bit (within one rounding of the ends, where ``-pi`` can come out
    for an angle a rounding above ``pi``). Takes a number, a numpy array (element-wise,
    returns an array) or a CasADi expression (whose derivative is 1 away from the jump).
    """
    if isinstance(angle, ca.SX | ca.MX | ca.DM):
        return angle + 2 * math.pi * ca.floor((math.pi - angle) / (2 * math.pi))
    angle = np.asarray(angle, dtype=float)
    wrapped = angle + 2 * math.pi * np.floor((math.pi - angle) / (2 * math.pi))
    return wrapped if wrapped.ndim else float(wrapped)
