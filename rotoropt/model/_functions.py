"""The CasADi Functions of a :class:`~rotoropt.model.Model`, built from one set of symbols.

:func:`build_functions` writes them onto the model: the rigid body under rotor speeds,
the BLDC motors, the rotor layout, then the nominal forms of each (``p`` folded in).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca

from rotoropt.model._loads import body_derivative, rotor_terms
from rotoropt.model._parameters import ModelParameters
from rotoropt.physics._motor import (
    motor_current,
    motor_speed_derivative,
    steady_state_speed,
    voltage_for_speed,
)
from rotoropt.physics._rigid_body import N_BODY_STATES, ROTOR_SPEEDS
from rotoropt.physics._rotor_geometry import allocation_matrix, rotor_position

if TYPE_CHECKING:
    from rotoropt.model._model import Model

__all__ = ["build_functions"]

_MOTOR_STEADY_FIELDS = ("v_max", "k_e", "k_tau", "resistance", "k_df", "k_torque")


@dataclass(frozen=True)
class _Symbols:
    """The symbols every Function of a :class:`Model` is built on."""

    x: ca.SX | ca.MX
    """(12,) rigid-body state."""
    xm: ca.SX | ca.MX
    """(12 + n,) state with the rotor speeds."""
    omega: ca.SX | ca.MX
    """(n,) rotor speeds, rad/s."""
    volts: ca.SX | ca.MX
    """(n,) motor voltages, V."""
    wind: ca.SX | ca.MX
    """(3,) wind velocity, NED m/s."""
    load: ca.SX | ca.MX
    """(n,) load torque on each motor, N m."""
    p: ca.SX | ca.MX
    """The parameter vector (:class:`ParameterLayout`)."""
    accel: ca.SX | ca.MX
    """(n,) rotor accelerations, rad/s^2."""

    @classmethod
    def make(cls, sym, n: int, n_parameters: int) -> _Symbols:
        return cls(
            x=sym.sym("x", N_BODY_STATES),
            xm=sym.sym("x", N_BODY_STATES + n),
            omega=sym.sym("omega", n),
            volts=sym.sym("v", n),
            wind=sym.sym("wind", 3),
            load=sym.sym("torque", n),
            p=sym.sym("p", n_parameters),
            accel=sym.sym("omega_dot", n),
        )


def build_functions(model: Model) -> None:
    """Build every CasADi Function of ``model`` (see :class:`Model`) and set it as an
    attribute: the parametric forms, then their nominal forms."""
    symbols = _Symbols.make(model.symbol, model.n_rotors, len(model.parameters.names))
    params = model.parameters.unpack(symbols.p)
    flow = _rigid_body(model, symbols, params)
    _motors(model, symbols, params)
    _geometry(model, symbols, params)
    _nominal(model, symbols, flow)


def _rigid_body(model: Model, s: _Symbols, params: ModelParameters):
    """The rigid body under rotor speeds: ``wrench_param``, ``dynamics_param`` and the
    prescribed-acceleration form; returns the inflow expressions for ``inflow``."""
    x, omega, wind, p, accel = s.x, s.omega, s.wind, s.p, s.accel
    force, moment, thrust, torque, *flow = rotor_terms(model, x, omega, wind, params)
    xdot = body_derivative(model, x, omega, force, moment, params)
    xdot_accel = body_derivative(model, x, omega, force, moment, params, accel)
    model.wrench_param = ca.Function(
        "wrench_param",
        [x, omega, wind, p],
        [force, moment, thrust, torque],
        ["x", "omega", "wind", "p"],
        ["force", "moment", "thrust", "torque"],
    )
    model.dynamics_param = ca.Function(
        "dynamics_param", [x, omega, wind, p], [xdot], ["x", "omega", "wind", "p"], ["xdot"]
    )

    model._dynamics_accel_param = ca.Function(
        "dynamics_accel_param",
        [x, omega, accel, wind, p],
        [xdot_accel],
        ["x", "omega", "omega_dot", "wind", "p"],
        ["xdot"],
    )
    return flow


def _motors(model: Model, s: _Symbols, params: ModelParameters) -> None:
    """The BLDC motors: ``dynamics_motors_param``, ``electrical_param``,
    ``hold_voltage_param`` and the speed limit ``omega_max_param``."""
    xm, volts, wind, p = s.xm, s.volts, s.wind, s.p
    speeds = xm[ROTOR_SPEEDS]
    m_force, m_moment, _, m_torque = model.rotor_loads(xm[:N_BODY_STATES], speeds, wind, params)
    speed_dot = motor_speed_derivative(
        volts,
        speeds,
        m_torque,
        params.k_e,
        params.k_tau,
        params.resistance,
        params.k_df,
        params.rotor_inertia,
    )
    # The motors' own acceleration enters the body's reaction: one motor equation.
    body_dot = body_derivative(
        model, xm[:N_BODY_STATES], speeds, m_force, m_moment, params, speed_dot
    )
    model.dynamics_motors_param = ca.Function(
        "dynamics_motors_param",
        [xm, volts, wind, p],
        [ca.vertcat(body_dot, speed_dot)],
        ["x", "v", "wind", "p"],
        ["xdot"],
    )
    current = motor_current(volts, speeds, params.k_e, params.resistance)
    model.electrical_param = ca.Function(
        "electrical_param",
        [xm, volts, p],
        [current, ca.dot(volts, current)],
        ["x", "v", "p"],
        ["current", "power"],
    )
    model.hold_voltage_param = ca.Function(
        "hold_voltage_param",
        [s.omega, s.load, p],
        [
            voltage_for_speed(
                s.omega, s.load, params.k_e, params.k_tau, params.resistance, params.k_df
            )
        ],
        ["omega", "torque", "p"],
        ["v"],
    )
    model.omega_max_param = ca.Function(
        "omega_max_param",
        [p],
        [steady_state_speed(*(getattr(params, f) for f in _MOTOR_STEADY_FIELDS))],
        ["p"],
        ["omega_max"],
    )


def _geometry(model: Model, s: _Symbols, params: ModelParameters) -> None:
    """The rotor layout: ``allocation_param`` and the rotor positions."""
    n = model.n_rotors
    positions = [rotor_position(params.arm[i], params.angle[i], params.height[i]) for i in range(n)]
    model.allocation_param = ca.Function(
        "allocation_param",
        [s.p],
        [
            allocation_matrix(
                positions,
                [params.k_thrust[i] for i in range(n)],
                [params.k_torque[i] for i in range(n)],
                model.spin,
            )
        ],
        ["p"],
        ["A"],
    )
    model._positions_fun = ca.Function("positions", [s.p], [ca.horzcat(*positions)])


def _nominal(model: Model, s: _Symbols, flow) -> None:
    """The nominal forms of the parametric Functions, without ``p`` (and without
    ``wind`` where the name has no ``_wind``): the parameter vector enters as a
    constant, so SX folds it away."""
    p, x, xm, omega, volts, wind, load, accel = (
        s.p, s.x, s.xm, s.omega, s.volts, s.wind, s.load, s.accel
    )  # fmt: skip
    p0, calm = ca.DM(model.parameters.values), ca.DM.zeros(3, 1)
    forms = (  # name, parametric Function, its arguments, input names
        ("dynamics_wind", model.dynamics_param, (x, omega, wind), (x, omega, wind, p0)),
        ("dynamics", model.dynamics_param, (x, omega), (x, omega, calm, p0)),
        ("dynamics_accel", model._dynamics_accel_param, (x, omega, accel),
         (x, omega, accel, calm, p0)),
        ("dynamics_motors_wind", model.dynamics_motors_param, (xm, volts, wind),
         (xm, volts, wind, p0)),
        ("dynamics_motors", model.dynamics_motors_param, (xm, volts), (xm, volts, calm, p0)),
        ("wrench", model.wrench_param, (x, omega, wind), (x, omega, wind, p0)),
        ("electrical", model.electrical_param, (xm, volts), (xm, volts, p0)),
        ("hold_voltage", model.hold_voltage_param, (omega, load), (omega, load, p0)),
    )  # fmt: skip
    for name, parametric, inputs, arguments in forms:
        outputs = parametric(*arguments)
        outputs = list(outputs) if isinstance(outputs, tuple) else [outputs]
        names_in = parametric.name_in()[: len(inputs)]
        function = ca.Function(name, list(inputs), outputs, names_in, parametric.name_out())
        setattr(model, name, function)
    model.inflow = ca.Function(
        "inflow",
        [x, omega, wind],
        [ca.substitute(f, p, model.symbol(p0)) for f in flow],
        ["x", "omega", "wind"],
        ["induced", "hover_induced", "axial"],
    )
