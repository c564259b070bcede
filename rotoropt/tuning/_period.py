"""One outer period of a tuning flight with its cost terms, composed of small Functions.

:class:`rotoropt.sim._closed_loop.ClosedLoop.period` inlines the outer update, every inner
update and every physics step of a period into one SX expression. Its C code and that of
its reverse derivative (what the tuner compiles) repeat the inner update and the physics
step ``inner_per_outer`` times: 1.9 MB of C, ~25 s of gcc at ``-O1``. Here the same period
is an MX Function that calls two SX Functions, each generated once:

* ``tuning_outer``: the outer update (:meth:`ClosedLoop.outer`) of the controller state;
* ``tuning_tick``: one inner update (:meth:`ClosedLoop.inner`), the physics steps it holds
  (:meth:`ClosedLoop.plant_period`) and the cost terms of those steps.

The period calls ``tuning_outer`` once and ``tuning_tick`` ``inner_per_outer`` times, in
the order :attr:`ClosedLoop.period` evaluates them, without measurement noise and with every
rotor healthy (the tuner's flights). The generated C of the period and of its reverse
derivative (which calls the two Functions' own reverse derivatives) holds each body once:
0.66 MB, about a third of the inlined period's, for the same numbers (the cost and its
gradient agree bit for bit on the Crazyflie's default scenarios).

The cost terms accumulated at every physics step ``t_k`` are those of
:mod:`rotoropt.tuning._objective` (docs/tuning.md, "Formulation").
"""

from __future__ import annotations

import casadi as ca

from rotoropt.physics._rigid_body import N_BODY_STATES
from rotoropt.pid._gains import GAIN_NAMES
from rotoropt.pid._law import state_slices
from rotoropt.sim._closed_loop import ClosedLoop

__all__ = ["ACCUMULATED", "HEADROOM", "RHO", "period_cost"]

EPS = 1e-3
RHO = 50.0
HEADROOM = 0.02
ACCUMULATED = ("tracking", "effort", "smoothness", "saturation", "soft-max sum", "time")
"""Rows of the accumulator ``acc`` the period carries."""

_OPTIONS = {"cse": True}


def _tracking(objective: str, t, e2, start, dt):
    """ITAE or ISE increment of one step at time ``t`` (0 before the tracking ``start``)."""
    counted = t - start > -1e-9 * dt
    if objective == "itae":
        return counted * ca.fmax(t - start, 0) * ca.sqrt(e2 + EPS**2) * dt
    return counted * e2 * dt


def _step_terms(dt: float, tau, column, command, speed, previous, ref, scale, limits):
    """The cost terms of one physics step ending ``tau`` after the period's start: squared
    tracking error ``e2`` (position over ``scale[0]``, wrapped yaw over ``scale[1]``),
    effort, smoothness and the headroom / tilt excesses (``limits``: hover fraction, idle,
    ``1 - cos(max_tilt)``)."""
    hover_fraction, idle, tilt_cos_limit = limits
    # The reference row is the one at the period's start; within the period the reference
    # moves on with its velocity and acceleration (and yaw rate), so a moving reference is
    # not charged its own motion (exact for steps, O(jerk tau^3) else).
    target = ref[0:3] + tau * ref[3:6] + 0.5 * tau**2 * ref[6:9]
    position_error = ca.sumsqr(column[0:3] - target) / scale[0] ** 2
    yaw_target = ref[9] + tau * ref[10]
    yaw_error = ca.atan2(ca.sin(yaw_target - column[8]), ca.cos(yaw_target - column[8]))
    e2 = position_error + (yaw_error / scale[1]) ** 2
    effort = ca.sumsqr(speed - hover_fraction) * dt
    smooth = ca.sumsqr(command - previous)
    tilt = (1 - ca.cos(column[6]) * ca.cos(column[7])) / tilt_cos_limit - 1
    excess = ca.vertcat(command - (1 - HEADROOM), (idle + HEADROOM) - command, tilt)
    return e2, effort, smooth, excess


def _outer_function(loop: ClosedLoop) -> ca.Function:
    """``(x, xc, ref, gains, p_ctrl) -> xc``: the outer update, no measurement noise."""
    sym, s = loop.model.symbol, loop.sizes
    x, xc = sym.sym("x", s.nx), sym.sym("xc", s.nc)
    ref, gains = sym.sym("ref", 11), sym.sym("gains", len(GAIN_NAMES))
    pc = sym.sym("p_ctrl", s.n_params)
    outer = loop.outer(x[:N_BODY_STATES], ref, gains, pc, xc)
    return ca.Function(
        "tuning_outer", [x, xc, ref, gains, pc], [outer.state],
        ["x", "xc", "ref", "gains", "p_ctrl"], ["xc_next"], _OPTIONS,
    )  # fmt: skip


def _tick_function(loop: ClosedLoop, objective: str) -> ca.Function:
    """``(x, xc, acc, ref, gains, p, p_ctrl, wind, scale, omega_max, hover, tau0) ->
    (x, xc, acc)``: one inner update, its ``steps_per_inner`` physics steps (wind
    ``(3 steps_per_inner,)``) and their cost terms; ``tau0`` (s) is the end of the first of
    those steps after the period's start."""
    sym, s, n = loop.model.symbol, loop.sizes, loop.sizes.n_rotors
    x, xc, acc = sym.sym("x", s.nx), sym.sym("xc", s.nc), sym.sym("acc", len(ACCUMULATED))
    ref, gains = sym.sym("ref", 11), sym.sym("gains", len(GAIN_NAMES))
    p, pc = sym.sym("p", s.n_params), sym.sym("p_ctrl", s.n_params)
    wind = sym.sym("wind", 3 * loop.steps_per_inner)
    scale = sym.sym("scale", 3)  # position and yaw error normalisation, tracking start (s)
    omega_max, hover, tau0 = sym.sym("omega_max", n), sym.sym("hover", n), sym.sym("tau0")
    inner = loop.inner(x[:N_BODY_STATES], xc, gains, pc, ca.DM.ones(n))
    motor_gain = gains[GAIN_NAMES.index("motor_p")]
    x_next, log = loop.plant_period(loop.steps_per_inner)(
        x, inner.omega_cmd, motor_gain, p, pc, wind
    )
    states = log[loop.plant_log_layout()["state"], :]
    command = inner.omega_cmd / omega_max
    limits = (
        hover / omega_max,
        gains[GAIN_NAMES.index("idle")],
        1 - ca.cos(gains[GAIN_NAMES.index("max_tilt")]),
    )
    tracking, effort, smooth, saturation, ks, t = (acc[k] for k in range(len(ACCUMULATED)))
    previous = xc[state_slices(n)["omega_cmd"]] / omega_max
    for k in range(loop.steps_per_inner):
        t = t + loop.dt
        column = states[:, k]
        speed = column[N_BODY_STATES:] / omega_max if loop.motors else command
        e2, de, ds, excess = _step_terms(
            loop.dt, tau0 + k * loop.dt, column, command, speed, previous, ref, scale, limits
        )
        previous = command
        tracking = tracking + _tracking(objective, t, e2, scale[2], loop.dt)
        effort, smooth = effort + de, smooth + ds
        ks = ks + ca.sum1(ca.exp(RHO * excess))
        # The smooth saturation term: rotor excesses in units of the headroom (1 = at the
        # allocation's clip), the tilt's as it is; squared above 0 (C1 in the gains).
        scaled = ca.vertcat(excess[: 2 * n] / HEADROOM, excess[2 * n])
        saturation = saturation + ca.sumsqr(ca.fmax(scaled, 0)) * loop.dt
    names = ["x", "xc", "acc", "ref", "gains", "p", "p_ctrl", "wind", "scale", "omega_max"]
    return ca.Function(
        "tuning_tick",
        [x, xc, acc, ref, gains, p, pc, wind, scale, omega_max, hover, tau0],
        [x_next, inner.state, ca.vertcat(tracking, effort, smooth, saturation, ks, t)],
        [*names, "hover", "tau0"],
        ["x_next", "xc_next", "acc_next"],
        _OPTIONS,
    )


def period_cost(loop: ClosedLoop, objective: str) -> ca.Function:
    """One outer period with the accumulated cost terms of one flight.

    ``(x, xc, acc, ref, gains, p, p_ctrl, wind, scale, omega_max, hover) -> (x, xc, acc)``:
    ``acc`` (6,) the rows of :data:`ACCUMULATED`, ``ref`` (11,) the period's reference row,
    ``wind`` (3 steps,) per physics step, ``scale`` the position and yaw error scales and
    the tracking start (s). The vehicle's numbers (``omega_max``, hover speeds, parameters)
    are inputs, not constants, so the generated code, and its compiled library, depend only
    on the structure of the loop.
    """
    s, n = loop.sizes, loop.sizes.n_rotors
    outer, tick = _outer_function(loop), _tick_function(loop, objective)
    names = ["x", "xc", "acc", "ref", "gains", "p", "p_ctrl", "wind", "scale", "omega_max"]
    sizes = [s.nx, s.nc, len(ACCUMULATED), 11, len(GAIN_NAMES), s.n_params, s.n_params]
    sizes += [3 * loop.steps, 3, n]
    ins = [ca.MX.sym(name, size) for name, size in zip(names, sizes, strict=True)]
    ins.append(ca.MX.sym("hover", n))
    x, xc, acc, ref, gains, p, pc, wind, scale, omega_max, hover = ins
    xc = outer(x, xc, ref, gains, pc)
    m = loop.steps_per_inner
    for j in range(loop.inner_per_outer):
        x, xc, acc = tick(
            x, xc, acc, ref, gains, p, pc, wind[3 * m * j : 3 * m * (j + 1)],
            scale, omega_max, hover, (j * m + 1) * loop.dt,
        )  # fmt: skip
    return ca.Function(
        "tuning_period", ins, [x, xc, acc], [*names, "hover"], ["x_next", "xc_next", "acc_next"]
    )
