"""Shaping primitives the PID's loops share: a clip and the square-root P law."""

from __future__ import annotations

import casadi as ca

__all__ = ["clip", "sqrt_p"]


def clip(x, lo, hi):
    return ca.fmin(ca.fmax(x, lo), hi)


def sqrt_p(error, gain, accel):
    """P on an error that becomes ``sqrt(2 a |e|)`` far away, so braking fits ``accel``."""
    k = ca.fmax(gain, 1e-6)
    linear = accel / (k * k)
    far = ca.sign(error) * ca.sqrt(2 * accel * ca.fmax(ca.fabs(error) - linear / 2, 0))
    return ca.if_else(ca.fabs(error) <= linear, k * error, far)
