"""The ports of the exported Functions: what each input and output is, its units and the
names of its entries, for the generated header and README."""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from rotoropt.model._model import Model
from rotoropt.physics._rigid_body import N_BODY_STATES, STATE_NAMES, STATE_UNITS
from rotoropt.pid._gains import GAIN_NAMES, gain_layout
from rotoropt.pid._law import CONTROLLER_STATE
from rotoropt.references._row import REFERENCE_FIELDS

__all__ = [
    "FunctionSignature",
    "Port",
    "controller_state_port",
    "gains_port",
    "measured_port",
    "parameter_port",
    "reference_port",
    "renamed",
    "rotor_port",
    "state_port",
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
def state_port(model: Model, motors: bool, name: str = "x", meaning: str = "state") -> Port:
    names = model.motor_state_names if motors else model.state_names
    units = model.state_units + ("rad/s",) * (model.n_rotors if motors else 0)
    entries = tuple(f"{n} ({u})" for n, u in zip(names, units, strict=True))
    return Port(name, len(names), f"{meaning} (CONVENTIONS.md order)", entries)


def measured_port() -> Port:
    entries = tuple(f"{n} ({u})" for n, u in zip(STATE_NAMES, STATE_UNITS, strict=True))
    return Port("y", N_BODY_STATES, "measured rigid-body state (estimate)", entries)


def reference_port() -> Port:
    entries = tuple(f"{n} ({u})" for n, u in zip(REFERENCE_FIELDS, _REFERENCE_UNITS, strict=True))
    return Port("ref", len(REFERENCE_FIELDS), "reference row, NED", entries)


def gains_port() -> Port:
    units = gain_layout().units
    entries = tuple(f"{n} ({u})" for n, u in zip(GAIN_NAMES, units, strict=True))
    return Port(
        "gains", len(GAIN_NAMES), "PID gains and limits (example values in main.c)", entries
    )


def controller_state_port(n: int, name: str = "xc", meaning: str = "controller state") -> Port:
    entries = []
    for segment, size in CONTROLLER_STATE:
        unit = _CONTROLLER_UNITS.get(segment, "-")
        count = n if size is None else size
        labels = [segment] if count == 1 else [f"{segment}[{k}]" for k in range(count)]
        entries += [f"{label} ({unit})" for label in labels]
    return Port(name, len(entries), meaning, tuple(entries))


def parameter_port(model: Model, name: str, meaning: str) -> Port:
    entries = []
    for label in model.parameters.names:
        field = label.split("[")[0]
        unit = _PARAMETER_UNITS.get(field)
        if unit is None:
            unit = "kg m^2" if field.startswith("I_") else "N/(m/s)^2"
        entries.append(f"{label} ({unit})")
    return Port(name, len(entries), meaning, tuple(entries))


def rotor_port(name: str, n: int, meaning: str) -> Port:
    return Port(name, n, meaning)


# -------------------------------------------------------------- Functions
def renamed(function: ca.Function, name: str, out_names=None) -> ca.Function:
    """``function`` under a stable C name, with dense outputs (the C buffers are plain arrays)."""
    ins = function.sx_in()
    outs = [ca.densify(out) for out in function.call(ins)]
    names_out = out_names or function.name_out()
    return ca.Function(name, ins, outs, function.name_in(), names_out, {"cse": True})
