"""Adapters to the peer simulators: the same vehicle, and its state, in each tool.

rotoropt works in NED / FRD with ZYX Euler angles and body-axis velocity
(``docs/conventions.md``). The peers both use z **up**:

``multirotor`` 0.5.0 (PyPI ``multirotor``, the source article's framework)
    inertial frame z up, body frame x forward, y left, z up (FLU), the same ZYX
    Euler angles and 12-entry state order as rotoropt (position, body velocity,
    roll/pitch/yaw, body rates); rotor arm angles measured from +x towards +y
    (counter-clockwise seen from above); ``clockwise = +1`` for a rotor turning
    clockwise seen from above (yaw reaction ``+k_drag Omega^2`` about +z up).
rotorpy 3.0.0
    inertial frame z up, body FLU, state dict ``x`` (position), ``v`` (INERTIAL
    velocity), ``q`` (body-to-world quaternion, scalar last ``[i, j, k, w]``),
    ``w`` (body rates), ``wind``, ``rotor_speeds`` (a first-order motor lag
    ``tau_m``); ``rotor_directions = +1`` also means clockwise seen from above.

Both z-up frames are rotoropt's frames turned half a turn about the x axis, so
every vector converts with ``F = diag(1, -1, -1)`` (NED -> "north, west, up",
FRD -> FLU) and every rotation matrix as ``F R F``. For ZYX Euler angles that
is ``(phi, theta, psi) -> (phi, -theta, -psi)``.

The peer vehicles are built FROM a rotoropt :class:`~rotoropt.Vehicle` (mass,
inertia, thrust/torque coefficients, geometry, spins, drag), so both tools
simulate the same physical vehicle. Only the peers' public classes and
methods are used. Attitude conversions use rotoropt's own CasADi rotation
(:func:`rotoropt.physics.rotation_body_from_inertial`) and scipy's
``Rotation`` for quaternions and Euler extraction.
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
from scipy.spatial.transform import Rotation

import rotoropt
from rotoropt.physics import rotation_body_from_inertial

__all__ = [
    "FLIP",
    "attitude_difference",
    "from_multirotor_state",
    "from_rotorpy_state",
    "hover_time_constant",
    "inertial_from_body",
    "multirotor_vehicle",
    "rotorpy_params",
    "rotorpy_vehicle",
    "to_multirotor_state",
    "to_rotorpy_state",
]

FLIP = np.diag([1.0, -1.0, -1.0])
"""Half a turn about x: NED <-> z-up inertial axes and FRD <-> FLU body axes."""

_phi, _theta, _psi = ca.SX.sym("phi"), ca.SX.sym("theta"), ca.SX.sym("psi")
_R_NB = ca.Function("R_nb", [_phi, _theta, _psi], [rotation_body_from_inertial(_phi, _theta, _psi)])

# rotorpy hard-codes g = 9.81 m/s^2 (Multirotor.g, SE3Control.g).
_ROTORPY_GRAVITY = 9.81


def as_peers_model_it(vehicle: rotoropt.Vehicle) -> rotoropt.Vehicle:
    """``vehicle`` without propeller diameters: rotor torque ``k_torque Omega^2`` in every
    flight state, as both peers model it (they have no momentum-theory torque; in hover the
    two torque models agree exactly)."""
    props = [dataclasses.replace(r.propeller, diameter=None) for r in vehicle.rotors]
    rotors = tuple(
        dataclasses.replace(r, propeller=p) for r, p in zip(vehicle.rotors, props, strict=True)
    )
    return vehicle.replace(rotors=rotors)


def inertial_from_body(euler) -> np.ndarray:
    """``R_bn`` (3, 3): body (FRD) -> inertial (NED) components, from rotoropt's model."""
    phi, theta, psi = np.asarray(euler, dtype=float)
    return np.asarray(_R_NB(phi, theta, psi), dtype=float).T


def _euler_from_inertial_from_body(r_bn: np.ndarray) -> np.ndarray:
    # R_bn = Rz(psi) Ry(theta) Rx(phi) as active rotations: scipy's intrinsic "ZYX".
    psi, theta, phi = Rotation.from_matrix(r_bn).as_euler("ZYX")
    return np.array([phi, theta, psi])


def attitude_difference(euler_a, euler_b) -> float:
    """Angle (rad) of the rotation between two ZYX attitudes: ``|log(R_a^T R_b)|``."""
    relative = inertial_from_body(euler_a).T @ inertial_from_body(euler_b)
    return float(Rotation.from_matrix(relative).magnitude())


def _check_peer_vehicle(vehicle: rotoropt.Vehicle, peer: str) -> None:
    for i, rotor in enumerate(vehicle.rotors):
        if rotor.propeller.model != "quadratic":
            raise ValueError(
                f"{vehicle.name}: rotors[{i}] uses the {rotor.propeller.model!r} propeller model; "
                f"{peer} is compared with quadratic (k_thrust Omega^2) rotors only"
            )


# ----------------------------------------------------------------------------- multirotor
def multirotor_vehicle(
    vehicle: rotoropt.Vehicle, *, dt: float, motors: bool = False, speed_voltage_scaling=None
):
    """A ``multirotor.simulation.Multirotor`` with the vehicle's numbers, float64.

    Parameters
    ----------
    vehicle : rotoropt.Vehicle
        Quadratic rotors at zero height (multirotor places rotors in the b1-b2 plane).
    dt : float, s
        multirotor's step (``SimulationParams.dt``); note that it also sets the
        number of decimals multirotor rounds its state derivative to.
    motors : bool
        Give every propeller multirotor's ``MotorParams`` built from the vehicle's
        BLDC motor (``k_emf = k_e``, resistance, rotor inertia, ``k_df``). Then
        ``step_speeds`` takes speed signals scaled to volts by
        ``speed_voltage_scaling`` (V per rad/s; default 1: the signal is the voltage).
        Without motors, rotor speeds act instantly (the rotoropt ``dynamics`` case).

    Aerodynamic drag is not modelled by multirotor; the vehicle's ``aero`` is ignored.
    """
    from multirotor.simulation import Multirotor
    from multirotor.vehicle import (
        BatteryParams,
        MotorParams,
        PropellerParams,
        SimulationParams,
        VehicleParams,
    )

    _check_peer_vehicle(vehicle, "multirotor")
    if any(rotor.height != 0 for rotor in vehicle.rotors):
        raise ValueError(f"{vehicle.name}: multirotor puts every rotor at zero height")
    propellers = []
    for rotor in vehicle.rotors:
        motor = None
        if motors:
            motor = MotorParams(
                resistance=rotor.motor.resistance,
                k_emf=rotor.motor.k_e,
                k_torque=rotor.motor.torque_constant,
                moment_of_inertia=rotor.motor.rotor_inertia,
                k_df=rotor.motor.k_df,
                speed_voltage_scaling=1.0
                if speed_voltage_scaling is None
                else speed_voltage_scaling,
            )
        propellers.append(
            PropellerParams(
                # Only used by multirotor's (commented-out) rotor-acceleration torque.
                moment_of_inertia=rotor.motor.rotor_inertia,
                use_thrust_constant=True,
                k_thrust=rotor.propeller.k_thrust,
                k_drag=rotor.propeller.k_torque,
                motor=motor,
            )
        )
    inertia = FLIP @ vehicle.inertia_matrix @ FLIP
    params = VehicleParams(
        mass=vehicle.mass,
        inertia_matrix=inertia,
        propellers=propellers,
        # FRD angle (from b1 towards b2, clockwise from above) -> FLU (counter-clockwise).
        angles=np.array([-rotor.angle for rotor in vehicle.rotors]),
        distances=np.array([rotor.arm for rotor in vehicle.rotors]),
        clockwise=np.array([rotor.spin for rotor in vehicle.rotors]),
        battery=BatteryParams(max_voltage=max(r.motor.v_max for r in vehicle.rotors)),
    )
    simulation = SimulationParams(dt=dt, g=vehicle.gravity, dtype=np.float64)
    return Multirotor(params, simulation)


def to_multirotor_state(x) -> np.ndarray:
    """rotoropt state (12,) -> multirotor state (12,): z up, FLU, ``(phi, -theta, -psi)``."""
    x = np.asarray(x, dtype=float)
    euler = x[6:9] * np.array([1.0, -1.0, -1.0])
    return np.concatenate([FLIP @ x[0:3], FLIP @ x[3:6], euler, FLIP @ x[9:12]])


def from_multirotor_state(s) -> np.ndarray:
    """multirotor state (12,) -> rotoropt state (12,). The map is its own inverse."""
    return to_multirotor_state(s)


# -------------------------------------------------------------------------------- rotorpy
def hover_time_constant(model: rotoropt.Model) -> np.ndarray:
    """Linearised motor time constants at hover (n,), s, from rotoropt's motor model.

    ``tau_i = -1 / (d Omega_dot_i / d Omega_i)`` at the hover speeds and their
    holding voltages; used as rotorpy's first-order ``tau_m``.
    """
    n = model.n_rotors
    omega = rotoropt.analysis.hover_rotor_speeds(model)
    x = np.concatenate([np.zeros(12), omega])
    _, _, _, torque = model.wrench(x[:12], omega, np.zeros(3))
    volts = np.asarray(model.hold_voltage(omega, torque), dtype=float).ravel()
    xs = ca.SX.sym("x", 12 + n)
    jac = ca.Function("J", [xs], [ca.jacobian(model.dynamics_motors(xs, volts)[12:], xs[12:])])
    return -1.0 / np.diag(np.asarray(jac(x), dtype=float))


def rotorpy_params(
    vehicle: rotoropt.Vehicle, *, tau_m: float | None = None, omega_max: float | None = None
) -> dict:
    """rotorpy's ``quad_params`` dict for the vehicle (z-up FLU), from the vehicle's numbers.

    Body drag ``c_D`` and rotor drag ``k_d`` come from ``vehicle.aero`` (the same
    forms as rotoropt's); rotorpy's extra effects with no rotoropt counterpart
    (induced inflow ``k_z``, translational lift ``k_h``, flapping ``k_flap``,
    motor noise) are zero. ``tau_m`` defaults to the mean hover time constant of
    rotoropt's motor model, ``omega_max`` to the largest steady rotor speed.
    """
    _check_peer_vehicle(vehicle, "rotorpy")
    if vehicle.n_rotors != 4:
        raise ValueError(f"{vehicle.name}: rotorpy 3.0.0's state vector holds exactly 4 rotors")
    if vehicle.gravity != _ROTORPY_GRAVITY:
        raise ValueError(f"{vehicle.name}: gravity = {vehicle.gravity}; rotorpy fixes g = 9.81")
    k_thrust = {r.propeller.k_thrust for r in vehicle.rotors}
    k_torque = {r.propeller.k_torque for r in vehicle.rotors}
    if len(k_thrust) > 1 or len(k_torque) > 1:
        raise ValueError(f"{vehicle.name}: rotorpy needs the same propeller on every rotor")
    model = rotoropt.Model(vehicle, rotor_inertia=False)
    if tau_m is None:
        tau_m = float(np.mean(hover_time_constant(model)))
    if omega_max is None:
        omega_max = float(np.max(model.omega_max))
    inertia = FLIP @ vehicle.inertia_matrix @ FLIP
    c_dx, c_dy, c_dz = vehicle.aero.drag
    return {
        "mass": vehicle.mass,
        "Ixx": inertia[0, 0],
        "Iyy": inertia[1, 1],
        "Izz": inertia[2, 2],
        "Ixy": inertia[0, 1],
        "Ixz": inertia[0, 2],
        "Iyz": inertia[1, 2],
        "num_rotors": 4,
        "rotor_pos": {f"r{i + 1}": FLIP @ rotor.position for i, rotor in enumerate(vehicle.rotors)},
        "rotor_directions": np.array([rotor.spin for rotor in vehicle.rotors]),
        "rI": np.zeros(3),
        "c_Dx": c_dx,
        "c_Dy": c_dy,
        "c_Dz": c_dz,
        "k_eta": k_thrust.pop(),
        "k_m": k_torque.pop(),
        "k_d": vehicle.aero.rotor_drag,
        "k_z": 0.0,
        "k_h": 0.0,
        "k_flap": 0.0,
        "tau_m": tau_m,
        "rotor_speed_min": 0.0,
        "rotor_speed_max": omega_max,
        "motor_noise_std": 0.0,
    }


def rotorpy_vehicle(
    vehicle: rotoropt.Vehicle,
    *,
    aero: bool = False,
    method: str = "DOP853",
    rtol: float = 1e-12,
    atol: float = 1e-12,
    **params,
):
    """A ``rotorpy.vehicles.multirotor.Multirotor`` commanded by motor speeds.

    ``aero=False`` switches off rotorpy's drag terms (compare with a vehicle
    without ``aero``); ``aero=True`` uses the vehicle's own drag coefficients.
    ``method``, ``rtol``, ``atol`` go to rotorpy's ``scipy.integrate.solve_ivp``
    (rotorpy's own default is ``RK45`` at scipy's default tolerances).
    Other keywords go to :func:`rotorpy_params`.
    """
    from rotorpy.vehicles.multirotor import Multirotor

    quad = rotorpy_params(vehicle, **params)
    kwargs = {"method": method}
    if rtol is not None:
        kwargs.update(rtol=rtol, atol=atol)
    return Multirotor(
        quad,
        initial_state=to_rotorpy_state(np.zeros(12), np.zeros(4)),
        control_abstraction="cmd_motor_speeds",
        aero=aero,
        integrator_kwargs=kwargs,
    )


def to_rotorpy_state(x, rotor_speeds) -> dict:
    """rotoropt state (12,) and rotor speeds (n,) -> rotorpy state dict (z up, FLU, quaternion)."""
    x = np.asarray(x, dtype=float)
    r_bn = inertial_from_body(x[6:9])
    r_world_body = FLIP @ r_bn @ FLIP
    return {
        "x": FLIP @ x[0:3],
        "v": FLIP @ (r_bn @ x[3:6]),
        "q": Rotation.from_matrix(r_world_body).as_quat(),
        "w": FLIP @ x[9:12],
        "wind": np.zeros(3),
        "rotor_speeds": np.array(rotor_speeds, dtype=float),
    }


def from_rotorpy_state(state: dict) -> np.ndarray:
    """rotorpy state dict -> rotoropt state (12,) (NED, FRD, ZYX Euler angles)."""
    r_world_body = Rotation.from_quat(state["q"]).as_matrix()
    r_bn = FLIP @ r_world_body @ FLIP
    euler = _euler_from_inertial_from_body(r_bn)
    velocity_body = r_bn.T @ (FLIP @ np.asarray(state["v"], dtype=float))
    return np.concatenate(
        [FLIP @ np.asarray(state["x"], dtype=float), velocity_body, euler, FLIP @ state["w"]]
    )
