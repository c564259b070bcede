"""The Functions and port documentation behind :func:`rotoropt.export_c`.

Each builder returns ``(Function, FunctionSignature, example inputs)`` triples. The
Functions are the library's own: :class:`Model`'s dynamics, :func:`explicit_rk_step`,
``ClosedLoop.period``, and the PID updates of ``_pid`` composed exactly as
``ClosedLoop.period`` composes them (same bounds, allocation and motor inverse).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from rotoropt.analysis._allocation import hover_rotor_speeds
from rotoropt.model._integrators import explicit_rk_step
from rotoropt.model._model import Model
from rotoropt.physics._rigid_body import N_BODY_STATES, STATE_NAMES, STATE_UNITS
from rotoropt.pid._gains import GAIN_NAMES, PidGains, gain_layout
from rotoropt.pid._law import CONTROLLER_STATE, INTERNAL_NAMES, speed_loop_voltage
from rotoropt.references._curves import REFERENCE_FIELDS
from rotoropt.sim._closed_loop import ClosedLoop
from rotoropt.sim._setup import initial_controller_state, initial_state

__all__ = [
    "FunctionSignature",
    "Port",
    "closed_loop_functions",
    "controller_functions",
    "dynamics_functions",
]

_PARAMETER_UNITS = {
    "mass": "kg",
    "gravity": "m/s^2",
    "arm": "m",
    "angle": "rad",
    "height": "m",
    "k_thrust": "N/(rad/s)^2",
    "k_torque": "N m/(rad/s)^2",
    "k_e": "V s/rad",
    "k_tau": "N m/A",
    "resistance": "ohm",
    "k_df": "N m s/rad",
    "rotor_inertia": "kg m^2",
    "v_max": "V",
    "diameter": "m",
    "air_density": "kg/m^3",
    "rotor_drag": "N s/m per rad/s",
}
_CONTROLLER_UNITS = {
    "vel_int": "m/s^2",
    "vel_prev": "m/s NED",
    "vel_dfilt": "m/s^2",
    "acc_des": "m/s^2 NED",
    "yaw_ref": "rad",
    "yaw_rate_ff": "rad/s",
    "acc_ff_prev": "m/s^2 NED",
    "jerk_ff": "m/s^3 NED",
    "rate_int": "rad/s^2",
    "rate_prev": "rad/s",
    "rate_dfilt": "rad/s^2",
    "saturation": "flag",
    "omega_cmd": "rad/s",
}
_REFERENCE_UNITS = ("m",) * 3 + ("m/s",) * 3 + ("m/s^2",) * 3 + ("rad", "rad/s")


@dataclass(frozen=True)
class Port:
    """One input or output of an exported function: a dense column of ``size`` doubles."""

    name: str
    size: int
    meaning: str
    """What it is, with its unit (or a pointer to :attr:`entries`)."""
    entries: tuple[str, ...] = ()
    """``"name (unit)"`` of each entry, in order, when the entries differ."""


@dataclass(frozen=True)
class FunctionSignature:
    """The C entry point ``name(arg, res, iw, w, mem)`` and its documented ports."""

    name: str
    summary: str
    rate: float | None
    """How often to call it (Hz), or ``None`` when that is the caller's choice."""
    inputs: tuple[Port, ...]
    outputs: tuple[Port, ...]

    def __str__(self) -> str:
        ins = ", ".join(f"{p.name}[{p.size}]" for p in self.inputs)
        outs = ", ".join(f"{p.name}[{p.size}]" for p in self.outputs)
        return f"{self.name}({ins}) -> ({outs})"


# ------------------------------------------------------------------ ports
def _state_port(model: Model, motors: bool, name: str = "x", meaning: str = "state") -> Port:
    names = model.motor_state_names if motors else model.state_names
    units = model.state_units + ("rad/s",) * (model.n_rotors if motors else 0)
    entries = tuple(f"{n} ({u})" for n, u in zip(names, units, strict=True))
    return Port(name, len(names), f"{meaning} (CONVENTIONS.md order)", entries)


def _measured_port() -> Port:
    entries = tuple(f"{n} ({u})" for n, u in zip(STATE_NAMES, STATE_UNITS, strict=True))
    return Port("y", N_BODY_STATES, "measured rigid-body state (estimate)", entries)


def _reference_port() -> Port:
    entries = tuple(f"{n} ({u})" for n, u in zip(REFERENCE_FIELDS, _REFERENCE_UNITS, strict=True))
    return Port("ref", len(REFERENCE_FIELDS), "reference row, NED", entries)


def _gains_port() -> Port:
    units = gain_layout().units
    entries = tuple(f"{n} ({u})" for n, u in zip(GAIN_NAMES, units, strict=True))
    return Port(
        "gains", len(GAIN_NAMES), "PID gains and limits (example values in main.c)", entries
    )


def _controller_state_port(n: int, name: str = "xc", meaning: str = "controller state") -> Port:
    entries = []
    for segment, size in CONTROLLER_STATE:
        unit = _CONTROLLER_UNITS.get(segment, "-")
        count = n if size is None else size
        labels = [segment] if count == 1 else [f"{segment}[{k}]" for k in range(count)]
        entries += [f"{label} ({unit})" for label in labels]
    return Port(name, len(entries), meaning, tuple(entries))


def _parameter_port(model: Model, name: str, meaning: str) -> Port:
    entries = []
    for label in model.parameters.names:
        field = label.split("[")[0]
        unit = _PARAMETER_UNITS.get(field)
        if unit is None:
            unit = "kg m^2" if field.startswith("I_") else "N/(m/s)^2"
        entries.append(f"{label} ({unit})")
    return Port(name, len(entries), meaning, tuple(entries))


def _rotor_port(name: str, n: int, meaning: str) -> Port:
    return Port(name, n, meaning)


# -------------------------------------------------------------- Functions
def _renamed(function: ca.Function, name: str, out_names=None) -> ca.Function:
    """``function`` under a stable C name, with dense outputs (the C buffers are plain arrays)."""
    ins = function.sx_in()
    outs = [ca.densify(out) for out in function.call(ins)]
    names_out = out_names or function.name_out()
    return ca.Function(name, ins, outs, function.name_in(), names_out, {"cse": True})


def dynamics_functions(model: Model, motors: bool, dt: float, tableau):
    n = model.n_rotors
    hover = _hover(model)
    x_hover = np.zeros(N_BODY_STATES)
    x_hover[2] = -1.0
    items = []
    variants = [(False, model.dynamics)] + ([(True, model.dynamics_motors)] if motors else [])
    for with_motors, f in variants:
        base = "dynamics_motors" if with_motors else "dynamics"
        x_port = _state_port(model, with_motors)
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
                _renamed(f, base),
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
                _renamed(step, f"{base}_step"),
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
        _state_port(model, motors, meaning="plant state"),
        _controller_state_port(n),
        Port("totals", 2, "accumulated [energy (J), time with the allocation saturated (s)]"),
        _reference_port(),
        _gains_port(),
        _parameter_port(model, "p", "plant parameters (nominal values in main.c)"),
        _parameter_port(model, "p_ctrl", "parameters of the controller's model"),
        Port(
            "wind",
            3 * loop.steps,
            f"wind velocity NED (m/s) for each of the {loop.steps} physics steps, "
            "step k at [3k, 3k+3)",
        ),
        _rotor_port("health", n, "rotor effectiveness (1 healthy, 0 failed)"),
        Port(
            "noise",
            N_BODY_STATES * loop.inner_per_outer,
            f"sensor noise added to x[0:12] at each of the {loop.inner_per_outer} inner "
            "updates, update j at [12j, 12j+12) (units of x)",
        ),
    )
    outputs = (
        _state_port(model, motors, "x_next", "plant state after the period"),
        _controller_state_port(n, "xc_next", "controller state after the period"),
        Port("totals_next", 2, "totals after the period"),
    )
    summary = (
        f"one outer period ({loop.period_time:g} s): outer PID update, {loop.inner_per_outer} "
        f"inner updates, {loop.steps} {loop.tableau.name.upper()} steps of {dt:g} s "
        f"({'BLDC motors with the speed loop' if motors else 'ideal actuators'})"
    )
    function = _renamed(loop.period, "closed_loop_period")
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
        (_measured_port(), _controller_state_port(n), _reference_port(), _gains_port()),
        (
            _controller_state_port(n, "xc_next", "controller state after the update"),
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
            _measured_port(),
            _controller_state_port(n),
            _gains_port(),
            _rotor_port("health", n, "rotor effectiveness"),
        ),
        (
            _controller_state_port(n, "xc_next", "controller state after the update"),
            _rotor_port("omega_cmd", n, "rotor-speed command (rad/s), hold until next"),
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
            _rotor_port("omega_cmd", n, "rotor-speed command (rad/s)"),
            _rotor_port("omega", n, "measured rotor speeds (rad/s)"),
            _gains_port(),
        ),
        (_rotor_port("v", n, "motor voltages (V), in [0, v_max]"),),
    )
    hover = _hover(model)
    return function, signature, (hover, 0.98 * hover, gains.vector())


def _hover(model: Model) -> np.ndarray:
    return np.asarray(hover_rotor_speeds(model), dtype=float)


def _hover_torque(model: Model, speeds: np.ndarray) -> np.ndarray:
    return np.asarray(
        model.wrench(np.zeros(N_BODY_STATES), speeds, np.zeros(3))[3], dtype=float
    ).ravel()
