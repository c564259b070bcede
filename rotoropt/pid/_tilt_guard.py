"""The tilt limit held in flight: a brake on the attitude loop's tilt-rate command.

The outer loop never asks for more than ``max_tilt`` (:func:`rotoropt.pid._law.outer_update`),
but the attitude P loop reaches that set point through the rate loop, which lags its
command. Modelled as ``d(omega)/dt = (omega_ref - omega) / tau`` with ``tau = 1 / rate_p``
(the rate P law on ``M = I alpha``), a P law ``omega_ref = k (max_tilt - tilt)`` gives
``s^2 + s / tau + k / tau``: underdamped when ``rate_p < 4 att_p``, so the tilt overshoots
the limit (8 % for ``rate_p = 1.6 att_p``, as tuned gains have it).

The brake caps the Euler-rate command's component that grows the tilt at what the
square-root P law (gain ``att_p``, deceleration ``BRAKE_SHARE`` of the rotors' roll/pitch
authority at the wanted thrust) allows on the tilt margin *predicted* one lag ahead,
``margin - tau d(tilt)/dt``. In the linear region the loop becomes
``s^2 + s (1/tau + k) + k / tau = (s + k)(s + 1/tau)``: two real poles for every ``k`` and
``tau``, so in that model the tilt creeps up to the limit without crossing it; the
square-root branch keeps the braking within what the rotors can give when the rate loop
saturates the allocation (the hexacopter's default gains). While the tilt sweeps round the
limit (a figure-eight), the lagging rate also drifts outward by ``v^2 tau / tilt`` (``v``
the sweep rate), which the prediction adds. The brake works on
``h = cos(phi) cos(theta)`` (``dh/dt = -n . (phi', theta')`` with ``n = (sin phi cos theta,
cos phi sin theta)``), smooth at hover, where it is idle; it acts after the per-axis rate
limit and the braked command is brought back within that limit by one common scale.
Unmodelled: the motors' lag and the rate integrator. Measured (2 m step, default and
tuned gains of the four presets): peak tilt 26.0-34.98 deg against 35 deg. On the
held-out figure-eight at the tilt limit (docs/tuning.md) the tilt passes 35 deg by up to
0.7 deg on the quadrotors and by 2.4 deg on the hexacopter, whose allocation then gives
only 20-25 % of the roll/pitch moment asked (rotors at full speed and at idle), so the
deceleration the brake plans with is not there.
"""

from __future__ import annotations

import casadi as ca

from rotoropt.pid._shapes import sqrt_p

__all__ = ["roll_pitch_authority", "tilt_brake"]

BRAKE_SHARE = 0.5
"""Share of the rotors' roll/pitch authority the brake plans to decelerate the tilt with:
the rest covers the rate loop's lag behind its command and the yaw share of the rotors."""


def roll_pitch_authority(allocation, health, inertia, thrust, lower, upper):
    """Angular acceleration (rad/s^2) the rotors can give about the weaker of roll and pitch
    while keeping ``thrust`` (N): every rotor moves by the room its speed has left at the
    equal share of ``thrust``, each the way its arm turns the body (exact for a symmetric
    layout; ``allocation`` (4, n), ``health`` (n,), ``lower``/``upper`` (n,) Omega^2 bounds)."""
    k_thrust = allocation[0, :].T * health
    share = thrust / ca.fmax(ca.sum1(k_thrust), 1e-12)  # Omega^2 of each rotor
    room = ca.fmax(ca.fmin(share - lower, upper - share), 0)
    moment_x = ca.sum1(ca.fabs(allocation[1, :].T) * health * room)
    moment_y = ca.sum1(ca.fabs(allocation[2, :].T) * health * room)
    return ca.fmin(moment_x / inertia[0, 0], moment_y / inertia[1, 1])


def _euler_rates(phi, theta, body):
    """``(phi', theta')`` of the body rates ``body`` (3,): the first two rows of W."""
    sp, cp, tt = ca.sin(phi), ca.cos(phi), ca.tan(theta)
    return ca.vertcat(body[0] + sp * tt * body[1] + cp * tt * body[2], cp * body[1] - sp * body[2])


def tilt_brake(euler_rate_ref, phi, theta, rates, authority, g):
    """The Euler-rate command ``(phi', theta')`` (2,) rad/s with its tilt-growing component
    capped so that the tilt stops at ``max_tilt``: the allowed tilt rate is the square-root
    P law (gain ``att_p``, deceleration ``BRAKE_SHARE * authority``) on the tilt margin
    predicted one rate-loop lag ahead.

    ``rates`` (3,) measured body rates, rad/s; ``authority`` rad/s^2
    (:func:`roll_pitch_authority`); ``g`` the named gains.
    """
    sp, cp, st, ct = ca.sin(phi), ca.cos(phi), ca.sin(theta), ca.cos(theta)
    measured = _euler_rates(phi, theta, rates)
    # n . (phi', theta') = -d(cos phi cos theta)/dt = sin(tilt) d(tilt)/dt.
    n = ca.vertcat(sp * ct, cp * st)
    cos_tilt = cp * ct
    # sin(tilt), kept from 0: the brake acts only near max_tilt (>= 0.05 rad, _gains.py),
    # and the epsilon keeps the derivative finite at hover (the tuner differentiates).
    sin_tilt = ca.fmax(ca.sqrt(1 - cos_tilt**2 + 1e-12), 0.02)
    tilt = ca.atan2(sin_tilt, cos_tilt)
    tau = 1 / ca.fmax(ca.fmin(g["rate_p_roll"], g["rate_p_pitch"]), 1e-6)
    # The rate loop's lag on a curved path: while the Euler rates sweep round the tilt
    # circle (radius ~ tilt) at speed v, the lagging rate points outward by v tau / tilt,
    # a drift of v^2 tau / tilt; over one lag that is tau^2 v^2 / tilt more tilt.
    outward = ca.dot(n, measured) / sin_tilt
    sweep2 = ca.fmax(ca.sumsqr(measured) - ca.dot(n, measured) ** 2 / (ca.sumsqr(n) + 1e-12), 0)
    margin = g["max_tilt"] - tilt - tau * outward - tau**2 * sweep2 / ca.fmax(tilt, 0.05)
    gain = ca.fmin(g["att_p_roll"], g["att_p_pitch"])
    allowed = sin_tilt * sqrt_p(margin, gain, BRAKE_SHARE * ca.fmax(authority, 1e-6))
    excess = ca.fmax(ca.dot(n, euler_rate_ref) - allowed, 0)
    return euler_rate_ref - excess * n / (ca.sumsqr(n) + 1e-12)
