"""Anti-windup of the cascaded PID's integrators (:mod:`rotoropt.pid._law`): conditional
integration against the limits the integrators feed.

An integrator stops growing in the directions that push its loop's output further into a
limit it is already held at, and keeps integrating in every other direction, so that it
still removes a steady error once the loop leaves the limit (Astrom & Hagglund, *Advanced
PID Control*, 2006, sec. 3.5, "conditional integration"); a hard limit bounds it besides.

* Velocity loop, horizontal: the tilt limit is a disc, ``|a_xy| <= (g - a_z) tan(max_tilt)``.
  While the demand lies outside it (or the inner loop's roll/pitch allocation saturates),
  the increment's component along the demand's outward direction is dropped when it points
  outward; the tangential component still integrates (the limit lets the direction turn).
* Velocity loop, vertical: frozen when the climb/descent acceleration limits or the
  allocation's thrust clip hold the demand and the increment pushes the same way.
* Rate loop: an axis is frozen while the allocation cannot deliver its moment and the
  increment pushes the same way as the demand.
"""

from __future__ import annotations

import casadi as ca

from rotoropt.pid._shapes import clip

__all__ = ["rate_integral", "velocity_integral"]


def _clamp_integrator(integral, increment, pushes_out, limit):
    """Integrate unless the output is saturated in the direction of the increment."""
    grown = ca.if_else(pushes_out, integral, integral + increment)
    return clip(grown, -limit, limit)


def _outward_free(increment, demand, saturated):
    """``increment`` (2,) without its component along ``demand`` (2,) when ``saturated`` and
    that component points outward (``increment . demand > 0``): then only the tangential
    component ``(increment . t) t`` is kept, ``t`` the unit vector normal to ``demand``."""
    norm = ca.sqrt(ca.fmax(ca.sumsqr(demand), 1e-24))
    tangent = ca.vertcat(-demand[1], demand[0]) / norm
    outward = ca.logic_and(saturated, ca.dot(increment, demand) > 0)
    return ca.if_else(outward, ca.dot(increment, tangent) * tangent, increment)


def velocity_integral(integral, increment, unsat, xy_scale, saturation, g):
    """The velocity integrators (3,) m/s^2 after ``increment`` (3,), conditioned on the
    limits: ``unsat`` (3,) is the demand before the tilt / vertical limits, ``xy_scale`` the
    tilt limit's horizontal scale (< 1: the demand lies outside the disc), ``saturation``
    the inner loop's (roll/pitch, thrust excess sign, yaw) flags, ``g`` the named gains."""
    xy_saturated = ca.logic_or(xy_scale < 1 - 1e-9, saturation[0] > 0.5)
    xy = clip(
        integral[0:2] + _outward_free(increment[0:2], unsat[0:2], xy_saturated),
        -g["int_limit_xy"],
        g["int_limit_xy"],
    )
    top = ca.logic_or(unsat[2] < -g["max_accel_up"], saturation[1] < -0.5)  # out of upward thrust
    bottom = ca.logic_or(unsat[2] > g["max_accel_down"], saturation[1] > 0.5)
    out_z = ca.logic_or(ca.logic_and(top, increment[2] < 0), ca.logic_and(bottom, increment[2] > 0))
    return ca.vertcat(xy, _clamp_integrator(integral[2], increment[2], out_z, g["int_limit_z"]))


def rate_integral(integral, increment, angular_acc, rp_saturated, yaw_saturated, g):
    """The rate integrators (3,) rad/s^2 after ``increment``, frozen on an axis whose
    allocation is saturated while the increment pushes the same way as the demand."""
    out = ca.vertcat(
        ca.logic_and(rp_saturated, increment[0] * angular_acc[0] > 0),
        ca.logic_and(rp_saturated, increment[1] * angular_acc[1] > 0),
        ca.logic_and(yaw_saturated, increment[2] * angular_acc[2] > 0),
    )
    return ca.vertcat(
        _clamp_integrator(integral[0:2], increment[0:2], out[0:2], g["int_limit_rp"]),
        _clamp_integrator(integral[2], increment[2], out[2], g["int_limit_yaw"]),
    )
