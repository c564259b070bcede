"""The loads on the airframe and its rigid-body derivative, as CasADi expressions of a
:class:`~rotoropt.model.Model`'s parameters: what every Function of the model is built from.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import casadi as ca

from rotoropt.model._parameters import ModelParameters
from rotoropt.physics._aero import body_drag, rotor_drag
from rotoropt.physics._frames import rotation_body_from_inertial
from rotoropt.physics._inflow import momentum_torque
from rotoropt.physics._propeller import quadratic_thrust, quadratic_torque
from rotoropt.physics._rigid_body import ATTITUDE, RATES, VELOCITY, rigid_body_derivative
from rotoropt.physics._rotor_geometry import rotor_position

if TYPE_CHECKING:
    from rotoropt.model._model import Model

__all__ = ["body_derivative", "rotor_terms"]

_MOMENTUM_FIELDS = ("k_torque", "k_thrust", "diameter", "air_density")


def rotor_terms(model: Model, state, speed, wind, params: ModelParameters):
    """:meth:`Model.rotor_loads` and the inflow ``(induced[n], hover[n], axial[n])`` (m/s)."""
    n = model.n_rotors
    velocity, euler, rates = state[VELOCITY], state[ATTITUDE], state[RATES]
    air_velocity = velocity - rotation_body_from_inertial(euler[0], euler[1], euler[2]) @ wind
    force = body_drag(air_velocity, params.drag)
    moment = ca.DM.zeros(3, 1)
    thrusts, torques, inflow = [], [], []
    for i in range(n):
        position = rotor_position(params.arm[i], params.angle[i], params.height[i])
        local_air = air_velocity + ca.cross(rates, position)
        if i in model._bemt:
            thrust, torque, _ = model._bemt[i](speed[i], -local_air[2])
        else:
            thrust = quadratic_thrust(params.k_thrust[i], speed[i])
            torque = quadratic_torque(params.k_torque[i], speed[i])
        flow = [0, 0, 0]
        if i in model.momentum_rotors:
            fields = (getattr(params, f)[i] for f in _MOMENTUM_FIELDS)
            torque, *flow = momentum_torque(*fields, speed[i], local_air, model.inflow_steps)
        inflow.append(ca.vertcat(*flow))
        rotor_force = ca.vertcat(0, 0, -thrust) + rotor_drag(local_air, speed[i], params.rotor_drag)
        force = force + rotor_force
        moment = (
            moment + ca.cross(position, rotor_force) + ca.vertcat(0, 0, -model.spin[i] * torque)
        )
        thrusts.append(thrust)
        torques.append(torque)
    flows = ca.horzcat(*inflow).T
    return force, moment, ca.vertcat(*thrusts), ca.vertcat(*torques), *ca.horzsplit(flows)


def body_derivative(model: Model, state, speed, force, moment, params, speed_dot=None):
    """The 12-state derivative under ``force``/``moment`` (body axes, gravity excluded)
    with rotors at ``speed`` (n,) rad/s accelerating at ``speed_dot`` (n,) rad/s^2.

    With :attr:`Model.rotor_inertia` the rotors' angular momentum
    ``h = sum_i spin_i J_i Omega_i b3`` adds ``-omega x h`` and their acceleration the
    reaction ``-sum_i spin_i J_i Omega_dot_i b3`` (``speed_dot=None``: none, ideal
    actuators). Works on any CasADi symbol type.
    """
    momentum = None
    if model.rotor_inertia:
        axis = ca.DM([0.0, 0.0, 1.0])
        spin_inertia = ca.DM(model.spin) * params.rotor_inertia
        momentum = axis * ca.dot(spin_inertia, speed)
        if speed_dot is not None:
            moment = moment - axis * ca.dot(spin_inertia, speed_dot)
    return rigid_body_derivative(
        state, force, moment, params.mass, params.inertia, params.gravity, momentum
    )
