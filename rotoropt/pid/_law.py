"""The cascaded PID, written once with CasADi operations (SX or MX, differentiable).

Outer update (position and velocity loops, ``outer_rate``)::

    position error --sqrt-P--> velocity ref (+ v_ff, limited) --PID--> acceleration (+ a_ff)
    --tilt / climb limits--> held acceleration set point a_des (NED)

Inner update (attitude and rate loops and allocation, ``inner_rate``)::

    a_des, yaw ref --> roll/pitch refs (exact inversion in the heading frame), thrust
    T = m (g - a_z) / (cos phi cos theta) at the measured tilt; attitude P (yaw error
    wrapped) --> Euler-rate refs (limited) --> body-rate refs through W^-1 --> rate PID
    --> angular acceleration --> M = I alpha + omega x I omega --> prioritised allocation

Speed loop (every physics step): ``v = v_hold(Omega_c) + K (Omega_c - Omega)`` clipped to
``[0, v_max]``, with ``v_hold`` the motor's steady-state inverse.

Derivatives act on the measurement through a first-order filter; integrators use
conditional integration against the limits they feed and a hard limit
(:mod:`rotoropt.pid._antiwindup`); the attitude loop brakes its tilt-rate command at the
tilt limit so the attitude does not overshoot it (:mod:`rotoropt.pid._tilt_guard`).
The controller state is one flat vector, laid out by :data:`CONTROLLER_STATE`.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from rotoropt.physics._frames import rotation_inertial_from_body, wrap_angle
from rotoropt.physics._rigid_body import RATES
from rotoropt.pid._antiwindup import rate_integral, velocity_integral
from rotoropt.pid._feedforward import attitude_for_acceleration as _attitude_for_acceleration
from rotoropt.pid._gains import GAIN_NAMES
from rotoropt.pid._mixer import prioritised_allocation
from rotoropt.pid._shapes import clip, sqrt_p
from rotoropt.pid._tilt_guard import roll_pitch_authority, tilt_brake
from rotoropt.references._row import (
    REF_ACCELERATION,
    REF_POSITION,
    REF_VELOCITY,
    REF_YAW,
    REF_YAW_RATE,
)

__all__ = [
    "CONTROLLER_STATE",
    "INTERNAL_NAMES",
    "InnerOutput",
    "OuterOutput",
    "controller_state_size",
    "inner_update",
    "outer_update",
    "speed_loop_voltage",
    "state_slices",
]

CONTROLLER_STATE = (
    ("vel_int", 3),
    ("vel_prev", 3),
    ("vel_dfilt", 3),
    ("acc_des", 3),
    ("yaw_ref", 1),
    ("yaw_rate_ff", 1),
    ("acc_ff_prev", 3),
    ("jerk_ff", 3),
    ("rate_int", 3),
    ("rate_prev", 3),
    ("rate_dfilt", 3),
    ("saturation", 3),
    ("omega_cmd", None),
)
"""Segments of the controller state vector (``None``: one entry per rotor)."""

INTERNAL_NAMES = (
    ("velocity_ref", ("vx_ref", "vy_ref", "vz_ref")),
    ("acceleration_ref", ("ax_ref", "ay_ref", "az_ref")),
    ("attitude_ref", ("phi_ref", "theta_ref", "psi_ref")),
    ("rate_ref", ("p_ref", "q_ref", "r_ref")),
    ("thrust_ref", ("T_ref",)),
    ("moment_ref", ("Mx_ref", "My_ref", "Mz_ref")),
    ("allocation_scale", ("s_roll_pitch", "s_yaw")),
)
"""Controller internals logged at every physics step: group name and column names."""


def controller_state_size(n_rotors: int) -> int:
    return sum(n_rotors if size is None else size for _, size in CONTROLLER_STATE)


def state_slices(n_rotors: int) -> dict[str, slice]:
    """``segment -> slice`` into the controller state vector."""
    out, k = {}, 0
    for name, size in CONTROLLER_STATE:
        size = n_rotors if size is None else size
        out[name] = slice(k, k + size)
        k += size
    return out


def _filtered_derivative(value, previous, filtered, tau, period):
    alpha = period / (tau + period)
    return filtered + alpha * ((value - previous) / period - filtered)


@dataclass(frozen=True)
class OuterOutput:
    state: object
    """Controller state after the update."""
    velocity_ref: object
    acceleration_ref: object


@dataclass(frozen=True)
class InnerOutput:
    state: object
    omega_cmd: object
    """(n,) rotor speed command, rad/s."""
    attitude_ref: object
    rate_ref: object
    thrust_ref: object
    moment_ref: object
    scales: object
    """(2,) share of roll/pitch and of yaw delivered by the allocation."""
    saturated: object
    """1 when the allocation could not deliver the wanted wrench, else 0."""


def _gains(vector):
    return {name: vector[k] for k, name in enumerate(GAIN_NAMES)}


def _vec(g, prefix, suffixes):
    return ca.vertcat(*[g[f"{prefix}_{s}"] for s in suffixes])


def outer_update(
    measured, reference, gains, gravity, state, n_rotors, period, drag=None
) -> OuterOutput:
    """Position and velocity loops: held thrust-acceleration set point, NED (m/s^2).

    ``measured`` (12,) state, ``reference`` (11,) row (REFERENCE_FIELDS order),
    ``gains`` flat vector, ``state`` controller state, ``period`` s. ``drag``, if given,
    is ``drag(velocity_ref, acceleration, acceleration_ref, psi) -> (drag[3], drag_rate[3])``
    (m/s^2, m/s^3, NED; :mod:`rotoropt.pid._feedforward`): the set point becomes the
    acceleration that thrust and gravity alone must give, ``a - drag``.
    """
    g = _gains(gains)
    sl = state_slices(n_rotors)
    position, velocity_body, euler = measured[0:3], measured[3:6], measured[6:9]
    velocity = rotation_inertial_from_body(euler[0], euler[1], euler[2]) @ velocity_body
    v_ref = _velocity_reference(reference[REF_POSITION] - position, reference, g)

    v_error = v_ref - velocity
    dfilt = _filtered_derivative(
        velocity, state[sl["vel_prev"]], state[sl["vel_dfilt"]], g["vel_d_tau"], period
    )
    integral = state[sl["vel_int"]]
    wanted = (
        _vec(g, "vel_p", "xyz") * v_error + integral - _vec(g, "vel_d", "xyz") * dfilt
    ) + reference[REF_ACCELERATION]
    if drag is None:
        drag_acc, drag_rate = ca.DM.zeros(3, 1), ca.DM.zeros(3, 1)
    else:
        drag_acc, drag_rate = drag(
            reference[REF_VELOCITY], wanted, reference[REF_ACCELERATION], euler[2]
        )
    unsat = wanted - drag_acc  # what thrust and gravity alone must give
    limits = (gravity, g["max_tilt"], g["max_accel_up"], g["max_accel_down"])
    acc, xy_scale = _limited_acceleration(unsat, *limits)
    increment = _vec(g, "vel_i", "xyz") * v_error * period
    new_integral = velocity_integral(
        integral, increment, unsat, xy_scale, state[sl["saturation"]], g
    )
    yaw_ref, yaw_rate = reference[REF_YAW], reference[REF_YAW_RATE]
    # Jerk of the reference from successive acceleration feed-forwards (one outer period
    # behind), less the drag's rate along the reference, carried through the tilt and
    # vertical limits (at the tilt limit only the direction may turn, so the attitude-rate
    # feed-forward must not push the tilt past it). The inner loop turns it into an
    # attitude-rate feed-forward.
    jerk = (reference[REF_ACCELERATION] - state[sl["acc_ff_prev"]]) / period - drag_rate
    jerk = _limited_acceleration_rate(unsat, jerk, *limits)
    new_state = ca.vertcat(
        new_integral,
        velocity,
        dfilt,
        acc,
        yaw_ref,
        yaw_rate,
        reference[REF_ACCELERATION],
        jerk,
        state[sl["rate_int"].start :],
    )
    return OuterOutput(new_state, v_ref, acc)


def _velocity_reference(error, reference, g):
    """The position loop: a square-root P law on the position ``error`` (NED, m) plus the
    reference velocity, within the horizontal speed and climb/descent limits (m/s)."""
    kp = _vec(g, "pos_p", "xyz")
    v_ref_xy = ca.vertcat(
        sqrt_p(error[0], kp[0], g["max_accel_xy"]), sqrt_p(error[1], kp[1], g["max_accel_xy"])
    )
    v_ref_z = sqrt_p(
        error[2], kp[2], ca.if_else(error[2] < 0, g["max_accel_up"], g["max_accel_down"])
    )
    v_ref_xy = v_ref_xy + reference[3:5]
    speed = ca.sqrt(ca.sumsqr(v_ref_xy) + 1e-12)
    v_ref_xy = v_ref_xy * ca.fmin(1, g["max_speed_xy"] / speed)
    v_ref_z = clip(v_ref_z + reference[5], -g["max_climb"], g["max_descent"])
    return ca.vertcat(v_ref_xy, v_ref_z)


def _limited_acceleration(unsat, gravity, max_tilt, max_up, max_down):
    """The thrust acceleration (NED, m/s^2) within the vertical limits and the combined tilt
    limit ``acos(cos phi cos theta) <= max_tilt``, i.e. ``|a_xy| <= (g - a_z) tan(max_tilt)``,
    and the horizontal scale applied (1 when the tilt limit is not active)."""
    a_z = clip(unsat[2], -max_up, max_down)
    horizontal = ca.sqrt(ca.sumsqr(unsat[0:2]) + 1e-12)
    xy_scale = ca.fmin(1, (gravity - a_z) * ca.tan(max_tilt) / horizontal)
    return ca.vertcat(unsat[0:2] * xy_scale, a_z), xy_scale


def _limited_acceleration_rate(unsat, rate, gravity, max_tilt, max_up, max_down):
    """Rate (m/s^3) of :func:`_limited_acceleration` when ``unsat`` changes at ``rate``."""
    u, j = ca.SX.sym("u", 3), ca.SX.sym("j", 3)
    limits = ca.SX.sym("limits", 4)
    acc, _ = _limited_acceleration(u, *ca.vertsplit(limits))
    derivative = ca.Function("limited_rate", [u, j, limits], [ca.jtimes(acc, u, j)])
    return derivative(unsat, rate, ca.vertcat(gravity, max_tilt, max_up, max_down))


def _attitude_rate_feedforward(acc, psi, gravity, jerk):
    """d(phi, theta)/dt (rad/s) of :func:`_attitude_for_acceleration` along ``jerk`` (m/s^3),
    at constant yaw."""
    a, j = ca.SX.sym("a", 3), ca.SX.sym("j", 3)
    psi_s, g_s = ca.SX.sym("psi"), ca.SX.sym("g")
    attitude = ca.vertcat(*_attitude_for_acceleration(a, psi_s, g_s))
    derivative = ca.Function("attitude_rate_ff", [a, psi_s, g_s, j], [ca.jtimes(attitude, a, j)])
    return derivative(acc, psi, gravity, jerk)


def inner_update(
    measured, gains, state, allocation, health, mass, gravity, inertia, lower, upper, period
) -> InnerOutput:
    """Attitude and rate loops and the prioritised allocation.

    ``allocation`` (4, n), ``health`` (n,), ``mass`` kg, ``inertia`` (3, 3), ``lower``,
    ``upper`` (n,) bounds on Omega^2; returns the rotor-speed command and internals.
    """
    g = _gains(gains)
    n = allocation.shape[1]
    sl = state_slices(n)
    phi, theta, psi = measured[6], measured[7], measured[8]
    rates = measured[RATES]
    acc = state[sl["acc_des"]]
    phi_ref, theta_ref = _attitude_for_acceleration(acc, psi, gravity)
    # Attitude-rate feed-forward: the exact directional derivative of the inversion above
    # along the reference jerk, so that curved paths do not lag by the attitude loop.
    rate_ff = _attitude_rate_feedforward(acc, psi, gravity, state[sl["jerk_ff"]])
    tilt = ca.fmax(ca.cos(phi) * ca.cos(theta), 0.5)
    thrust = mass * (gravity - acc[2]) / tilt
    yaw_ref = state[sl["yaw_ref"]]
    attitude_error = ca.vertcat(phi_ref - phi, theta_ref - theta, wrap_angle(yaw_ref - psi))
    authority = roll_pitch_authority(allocation, health, inertia, thrust, lower, upper)
    rate_ref = _rate_reference(
        attitude_error,
        rate_ff,
        state[sl["yaw_rate_ff"]],
        (phi, theta, rates, authority),
        g,
    )

    rate_error = rate_ref - rates
    dfilt = _filtered_derivative(
        rates, state[sl["rate_prev"]], state[sl["rate_dfilt"]], g["rate_d_tau"], period
    )
    integral = state[sl["rate_int"]]
    angular_acc = (
        _vec(g, "rate_p", ("roll", "pitch", "yaw")) * rate_error
        + integral
        - _vec(g, "rate_d", ("roll", "pitch", "yaw")) * dfilt
    )
    moment = inertia @ angular_acc + ca.cross(rates, inertia @ rates)
    mix = prioritised_allocation(allocation, ca.vertcat(thrust, moment), health, lower, upper)
    omega_cmd = ca.sqrt(mix.squared)

    increment = _vec(g, "rate_i", ("roll", "pitch", "yaw")) * rate_error * period
    rp_saturated = mix.roll_pitch_scale < 1 - 1e-9
    yaw_saturated = mix.yaw_scale < 1 - 1e-9
    new_integral = rate_integral(integral, increment, angular_acc, rp_saturated, yaw_saturated, g)
    saturation, saturated = _saturation_flags(
        mix.thrust - thrust, thrust, rp_saturated, yaw_saturated
    )
    # The outer loop holds its set point for a whole outer period, but the rate
    # feed-forward above turns the vehicle along the reference meanwhile: a held set point
    # would pull it back until the next outer update (a sawtooth at the outer rate in the
    # rotor commands, about +-5 % of the hover speed on the hexacopter's 0.2 Hz circle). So the
    # set point moves on with its own feed-forwards, the acceleration along the (limited)
    # jerk, within the tilt and vertical limits, and the yaw along the yaw-rate
    # feed-forward, until the outer loop sets it again.
    limits = (gravity, g["max_tilt"], g["max_accel_up"], g["max_accel_down"])
    acc_next, _ = _limited_acceleration(acc + state[sl["jerk_ff"]] * period, *limits)
    yaw_next = yaw_ref + state[sl["yaw_rate_ff"]] * period
    new_state = ca.vertcat(
        state[: sl["acc_des"].start],
        acc_next,
        yaw_next,
        state[sl["yaw_rate_ff"].start : sl["rate_int"].start],
        new_integral,
        rates,
        dfilt,
        saturation,
        omega_cmd,
    )
    return InnerOutput(
        state=new_state,
        omega_cmd=omega_cmd,
        attitude_ref=ca.vertcat(phi_ref, theta_ref, yaw_ref),
        rate_ref=rate_ref,
        thrust_ref=thrust,
        moment_ref=moment,
        scales=ca.vertcat(mix.roll_pitch_scale, mix.yaw_scale),
        saturated=saturated,
    )


def _rate_reference(attitude_error, rate_ff, yaw_rate_ff, measured, g):
    """The attitude loop: Euler-angle rates from P laws on ``attitude_error`` (rad) plus
    the feed-forwards, braked at the tilt limit (:func:`rotoropt.pid._tilt_guard.tilt_brake`,
    ``measured`` = (phi, theta, body rates, roll/pitch authority)), within the rate
    limits, as body rates (rad/s) through W^-1."""
    phi, theta = measured[0], measured[1]
    max_rate = g["max_rate_rp"]
    roll_pitch = clip(
        ca.vertcat(
            g["att_p_roll"] * attitude_error[0] + rate_ff[0],
            g["att_p_pitch"] * attitude_error[1] + rate_ff[1],
        ),
        -max_rate,
        max_rate,
    )
    # Brake after the rate limit, then bring the braked command back within it by one
    # common scale: a per-axis clip would turn its direction and could grow the tilt again.
    roll_pitch = tilt_brake(roll_pitch, *measured, g)
    roll_pitch = roll_pitch * ca.fmin(1, max_rate / ca.fmax(ca.mmax(ca.fabs(roll_pitch)), 1e-12))
    euler_rate = ca.vertcat(
        roll_pitch,
        clip(
            sqrt_p(attitude_error[2], g["att_p_yaw"], g["max_yaw_accel"]) + yaw_rate_ff,
            -g["max_yaw_rate"],
            g["max_yaw_rate"],
        ),
    )
    sp, cp, st, ct = ca.sin(phi), ca.cos(phi), ca.sin(theta), ca.cos(theta)
    w_inverse = ca.vertcat(
        ca.horzcat(1, 0, -st), ca.horzcat(0, cp, sp * ct), ca.horzcat(0, -sp, cp * ct)
    )
    return w_inverse @ euler_rate


def _saturation_flags(excess, thrust, rp_saturated, yaw_saturated):
    """The allocation's saturation as the controller state keeps it for the outer loop's
    anti-windup, ``(roll/pitch, sign of the thrust excess, yaw)``, and as one 0/1 flag."""
    tolerance = 1e-9 * (ca.fabs(thrust) + 1e-9)
    thrust_flag = ca.if_else(excess > tolerance, 1, ca.if_else(excess < -tolerance, -1, 0))
    saturation = ca.vertcat(
        ca.if_else(rp_saturated, 1, 0), thrust_flag, ca.if_else(yaw_saturated, 1, 0)
    )
    saturated = ca.if_else(
        ca.logic_or(ca.logic_or(rp_saturated, yaw_saturated), thrust_flag != 0), 1, 0
    )
    return saturation, saturated


def speed_loop_voltage(omega_cmd, omega, gain, hold_voltage, slope, v_max):
    """Voltage (n,) V: steady-state inverse plus speed feedback, clipped to ``[0, v_max]``.

    ``hold_voltage`` (n,) V holds ``omega_cmd`` steady; ``slope`` (n,) V s/rad is its
    derivative with respect to the speed; the feedback gain is ``gain * slope``.
    """
    return clip(hold_voltage + gain * slope * (omega_cmd - omega), 0, v_max)
