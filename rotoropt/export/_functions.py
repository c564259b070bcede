"""The Functions and port documentation behind :func:`rotoropt.export_c`.

Each builder returns ``(Function, FunctionSignature, example inputs)`` triples. The
Functions are the library's own: :class:`Model`'s dynamics, :func:`explicit_rk_step`,
``ClosedLoop.period``, and the PID updates of ``_pid`` composed exactly as
``ClosedLoop.period`` composes them (same bounds, allocation and motor inverse).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from rotoropt.analysis._allocation import hover_rotor_speeds
from rotoropt.export._ports import (
    FunctionSignature,
    Port,
    controller_state_port,
    gains_port,
    measured_port,
    parameter_port,
    reference_port,
    renamed,
    rotor_port,
    state_port,
)
from rotoropt.model._integrators import explicit_rk_step
from rotoropt.model._model import Model
from rotoropt.physics._rigid_body import N_BODY_STATES
from rotoropt.pid._gains import GAIN_NAMES, PidGains
from rotoropt.pid._law import INTERNAL_NAMES, speed_loop_voltage
from rotoropt.references._row import REFERENCE_FIELDS
from rotoropt.sim._closed_loop import ClosedLoop
from rotoropt.sim._setup import initial_controller_state, initial_state

__all__ = [
    "closed_loop_functions",
    "controller_functions",
    "dynamics_functions",
]


def dynamics_functions(model: Model, motors: bool, dt: float, tableau):
    n = model.n_rotors
    hover = _hover(model)
    x_hover = np.zeros(N_BODY_STATES)
    x_hover[2] = -1.0
    items = []
    variants = [(False, model.dynamics)] + ([(True, model.dynamics_motors)] if motors else [])
    for with_motors, f in variants:
        base = "dynamics_motors" if with_motors else "dynamics"
        x_port = state_port(model, with_motors)
        if with_motors:
            u_port = Port("v", n, "motor voltages (V), keep in [0, v_max]")
            x_example = np.concatenate([x_hover, hover])
            u_example = np.asarray(model.hold_voltage(hover, _hover_torque(model, hover)))
        else:
            u_port = Port("omega", n, "rotor speeds (rad/s), rotor order of the vehicle file")
            x_example, u_example = x_hover, hover
        example = (x_example, np.asarray(u_example, dtype=float).ravel())
        xdot = Port("xdot", x_port.size, "time derivative of x (units of x per second)")
        items.append(
            (
                renamed(f, base),
                FunctionSignature(
                    base,
                    "state derivative, nominal parameters, no wind",
                    None,
                    (x_port, u_port),
                    (xdot,),
                ),
                example,
            )
        )
        step = explicit_rk_step(f, dt, tableau)
        items.append(
            (
                renamed(step, f"{base}_step"),
                FunctionSignature(
                    f"{base}_step",
                    f"one {tableau.name.upper()} step of dt = {dt:g} s with the input held",
                    1 / dt,
                    (x_port, u_port),
                    (Port("x_next", x_port.size, f"state after dt = {dt:g} s"),),
                ),
                example,
            )
        )
    return items


def closed_loop_functions(model: Model, gains: PidGains, motors: bool, dt: float, tableau):
    loop = ClosedLoop.for_gains(model, gains, dt=dt, motors=motors, log=False, integrator=tableau)
    n = model.n_rotors
    ref = np.zeros(len(REFERENCE_FIELDS))
    ref[2] = -1.0
    x0 = initial_state(model, None, ref, motors)
    xc0 = initial_controller_state(loop, x0, ref, _hover(model))
    p0 = model.parameters.values
    example = (
        x0,
        xc0,
        np.zeros(2),
        ref,
        gains.vector(),
        p0,
        p0,
        np.zeros(3 * loop.steps),
        np.ones(n),
        np.zeros(N_BODY_STATES * loop.inner_per_outer),
    )
    inputs = (
        state_port(model, motors, meaning="plant state"),
        controller_state_port(n),
        Port("totals", 2, "accumulated [energy (J), time with the allocation saturated (s)]"),
        reference_port(),
        gains_port(),
        parameter_port(model, "p", "plant parameters (nominal values in main.c)"),
        parameter_port(model, "p_ctrl", "parameters of the controller's model"),
        Port(
            "wind",
            3 * loop.steps,
            f"wind velocity NED (m/s) for each of the {loop.steps} physics steps, "
            "step k at [3k, 3k+3)",
        ),
        rotor_port("health", n, "rotor effectiveness (1 healthy, 0 failed)"),
        Port(
            "noise",
            N_BODY_STATES * loop.inner_per_outer,
            f"sensor noise added to x[0:12] at each of the {loop.inner_per_outer} inner "
            "updates, update j at [12j, 12j+12) (units of x)",
        ),
    )
    outputs = (
        state_port(model, motors, "x_next", "plant state after the period"),
        controller_state_port(n, "xc_next", "controller state after the period"),
        Port("totals_next", 2, "totals after the period"),
    )
    summary = (
        f"one outer period ({loop.period_time:g} s): outer PID update, {loop.inner_per_outer} "
        f"inner updates, {loop.steps} {loop.tableau.name.upper()} steps of {dt:g} s "
        f"({'BLDC motors with the speed loop' if motors else 'ideal actuators'})"
    )
    function = renamed(loop.period, "closed_loop_period")
    signature = FunctionSignature("closed_loop_period", summary, gains.outer_rate, inputs, outputs)
    return [(function, signature, example)]


def controller_functions(model: Model, gains: PidGains, motors: bool, dt: float):
    """The controller alone, as its three rates run it: the outer update, the inner update
    and (with motors) the rotor speed loop, each with its signature and example inputs."""
    loop = ClosedLoop.for_gains(model, gains, dt=dt, motors=motors, log=False)
    pc = ca.DM(model.parameters.values)
    g = ca.SX.sym("gains", len(GAIN_NAMES))
    ref_row = np.zeros(len(REFERENCE_FIELDS))
    ref_row[2] = -1.0
    y0 = np.zeros(N_BODY_STATES)
    xc0 = initial_controller_state(loop, y0, ref_row, _hover(model))
    items = [
        _outer_item(loop, gains, g, pc, (y0, xc0, ref_row, gains.vector())),
        _inner_item(loop, gains, g, pc, (y0, xc0, gains.vector(), np.ones(model.n_rotors))),
    ]
    if motors:
        items.append(_speed_loop_item(loop, gains, g, pc, dt))
    return items


def _outer_item(loop: ClosedLoop, gains: PidGains, g, pc, example):
    n, nc = loop.model.n_rotors, loop.sizes.nc
    y = ca.SX.sym("y", N_BODY_STATES)
    xc = ca.SX.sym("xc", nc)
    ref = ca.SX.sym("ref", len(REFERENCE_FIELDS))
    outer = loop.outer(y, ref, g, pc, xc)
    function = ca.Function(
        "controller_outer",
        [y, xc, ref, g],
        [outer.state, outer.velocity_ref, outer.acceleration_ref],
        ["y", "xc", "ref", "gains"],
        ["xc_next", "velocity_ref", "acceleration_ref"],
        {"cse": True},
    )
    signature = FunctionSignature(
        "controller_outer",
        "position and velocity loops: new held acceleration set point (in xc)",
        gains.outer_rate,
        (measured_port(), controller_state_port(n), reference_port(), gains_port()),
        (
            controller_state_port(n, "xc_next", "controller state after the update"),
            Port("velocity_ref", 3, "velocity set point, NED (m/s)"),
            Port("acceleration_ref", 3, "acceleration set point, NED (m/s^2)"),
        ),
    )
    return function, signature, example


def _inner_item(loop: ClosedLoop, gains: PidGains, g, pc, example):
    n, nc = loop.model.n_rotors, loop.sizes.nc
    y = ca.SX.sym("y", N_BODY_STATES)
    xc = ca.SX.sym("xc", nc)
    health = ca.SX.sym("health", n)
    inner = loop.inner(y, xc, g, pc, health)
    internals = ca.vertcat(
        inner.attitude_ref,
        inner.rate_ref,
        inner.thrust_ref,
        inner.moment_ref,
        inner.scales,
    )
    function = ca.Function(
        "controller_inner",
        [y, xc, g, health],
        [inner.state, inner.omega_cmd, inner.saturated, internals],
        ["y", "xc", "gains", "health"],
        ["xc_next", "omega_cmd", "saturated", "internals"],
        {"cse": True},
    )
    groups = dict(INTERNAL_NAMES)
    internal_entries = tuple(
        c
        for group in ("attitude_ref", "rate_ref", "thrust_ref", "moment_ref", "allocation_scale")
        for c in groups[group]
    )
    signature = FunctionSignature(
        "controller_inner",
        "attitude and rate loops and the prioritised allocation: rotor-speed command",
        gains.inner_rate,
        (
            measured_port(),
            controller_state_port(n),
            gains_port(),
            rotor_port("health", n, "rotor effectiveness"),
        ),
        (
            controller_state_port(n, "xc_next", "controller state after the update"),
            rotor_port("omega_cmd", n, "rotor-speed command (rad/s), hold until next"),
            Port("saturated", 1, "1 when the allocation could not deliver the wrench"),
            Port(
                "internals",
                len(internal_entries),
                "attitude ref (rad), body-rate ref (rad/s), thrust ref (N), "
                "moment ref (N m), allocation scales (-)",
                internal_entries,
            ),
        ),
    )
    return function, signature, example


def _speed_loop_item(loop: ClosedLoop, gains: PidGains, g, pc, dt: float):
    model, n = loop.model, loop.model.n_rotors
    omega_cmd = ca.SX.sym("omega_cmd", n)
    omega = ca.SX.sym("omega", n)
    hold, slope, _ = loop.motor_inverse(omega_cmd, pc)
    motor_p = g[GAIN_NAMES.index("motor_p")]
    v_max = model.parameters.unpack(pc).v_max
    volts = speed_loop_voltage(omega_cmd, omega, motor_p, hold, slope, v_max)
    function = ca.Function(
        "controller_speed_loop",
        [omega_cmd, omega, g],
        [volts],
        ["omega_cmd", "omega", "gains"],
        ["v"],
        {"cse": True},
    )
    signature = FunctionSignature(
        "controller_speed_loop",
        "rotor speed loop (ESC): voltage from the command and the measured speed",
        1 / dt,
        (
            rotor_port("omega_cmd", n, "rotor-speed command (rad/s)"),
            rotor_port("omega", n, "measured rotor speeds (rad/s)"),
            gains_port(),
        ),
        (rotor_port("v", n, "motor voltages (V), in [0, v_max]"),),
    )
    hover = _hover(model)
    return function, signature, (hover, 0.98 * hover, gains.vector())


def _hover(model: Model) -> np.ndarray:
    return np.asarray(hover_rotor_speeds(model), dtype=float)


def _hover_torque(model: Model, speeds: np.ndarray) -> np.ndarray:
    return np.asarray(
        model.wrench(np.zeros(N_BODY_STATES), speeds, np.zeros(3))[3], dtype=float
    ).ravel()
