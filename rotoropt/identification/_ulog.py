"""PX4 ULog flight logs (through pyulog, the optional extra ``ulog``).

Topics read (PX4 uORB, first instance):

``vehicle_attitude``
    ``q[0..3]``: the Hamilton quaternion (w, x, y, z) of the rotation from the FRD body
    frame to NED. Converted to ZYX Euler angles (docs/conventions.md).
``vehicle_angular_velocity``
    ``xyz[0..2]``: body rates in FRD (rad/s): rotoropt's ``p, q, r`` as they are.
``vehicle_local_position``
    ``x, y, z`` (NED m) and ``vx, vy, vz`` (NED m/s); the velocity is rotated into body
    axes (``v_b = R_nb v_n``) with rotoropt's own rotation matrix.
``esc_status``
    ``esc[i].esc_rpm``: rotor speeds (rpm -> rad/s), in the vehicle file's rotor order
    unless ``motor_order`` says otherwise.
``actuator_outputs``
    ``output[i]``: PWM commands; with ``v_max`` they become voltages
    ``v_max (pwm - pwm_min) / (pwm_max - pwm_min)`` (a linear ESC), which lets the motor
    model estimate the rotor speeds when no ESC telemetry was logged.

PX4's topics come at their own rates; :func:`rotoropt.identification.resample` puts them
on one grid.
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np

from rotoropt.physics._frames import rotation_body_from_inertial
from rotoropt.physics._rigid_body import N_BODY_STATES, RATES

from ._log import FlightLog, resample

__all__ = ["euler_from_quaternion", "read_ulog"]

TOPICS = (
    "vehicle_local_position",
    "vehicle_attitude",
    "vehicle_angular_velocity",
    "actuator_outputs",
    "esc_status",
)


def euler_from_quaternion(q: np.ndarray) -> np.ndarray:
    """ZYX Euler angles (N, 3) (phi, theta, psi, rad) of Hamilton quaternions (N, 4)
    ``(w, x, y, z)`` that rotate body (FRD) vectors into NED."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    phi = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x**2 + y**2))
    theta = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    psi = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y**2 + z**2))
    return np.column_stack([phi, theta, psi])


def _body_velocity(euler: np.ndarray, velocity_ned: np.ndarray) -> np.ndarray:
    angles = ca.SX.sym("e", 3)
    rotate = ca.Function(
        "r", [angles], [rotation_body_from_inertial(angles[0], angles[1], angles[2])]
    )
    out = np.empty_like(velocity_ned)
    for k in range(len(euler)):
        out[k] = np.asarray(rotate(euler[k])) @ velocity_ned[k]
    return out


def _topic(ulog, name: str):
    found = [d for d in ulog.data_list if d.name == name]
    return min(found, key=lambda d: d.multi_id) if found else None


def _open(path):
    try:
        from pyulog import ULog
    except ImportError:
        raise ValueError(
            f"{path}: reading PX4 ULog needs pyulog: pip install 'rotoropt[ulog]'"
        ) from None
    try:
        ulog = ULog(str(path), list(TOPICS))
    except Exception as error:  # pyulog raises several types for a damaged file
        raise ValueError(f"{path}: not a readable ULog file ({error})") from None
    if _topic(ulog, "vehicle_attitude") is None or _topic(ulog, "vehicle_angular_velocity") is None:
        raise ValueError(
            f"{path}: the log needs vehicle_attitude and vehicle_angular_velocity; it has "
            f"{sorted({d.name for d in ulog.data_list})}"
        )
    return ulog


def _states(ulog, seconds) -> tuple[np.ndarray, np.ndarray]:
    """The state time base (the rate topic's, the fastest in PX4 logs) and the (n, 12)
    states on it; position and velocity NaN where ``vehicle_local_position`` is absent."""
    attitude = _topic(ulog, "vehicle_attitude")
    rates = _topic(ulog, "vehicle_angular_velocity")
    t_att = seconds(attitude)
    euler = euler_from_quaternion(np.column_stack([attitude.data[f"q[{i}]"] for i in range(4)]))
    euler[:, 2] = np.unwrap(euler[:, 2])
    t_rates = seconds(rates)
    state = np.full((t_rates.size, N_BODY_STATES), np.nan)
    state[:, RATES] = np.column_stack([rates.data[f"xyz[{i}]"] for i in range(3)])
    for k in range(3):
        state[:, 6 + k] = np.interp(t_rates, t_att, euler[:, k])
    position = _topic(ulog, "vehicle_local_position")
    if position is not None:
        t_pos = seconds(position)
        ned = np.column_stack([position.data[c] for c in ("x", "y", "z")])
        vel = np.column_stack([position.data[c] for c in ("vx", "vy", "vz")])
        euler_at_pos = np.column_stack([np.interp(t_pos, t_att, euler[:, k]) for k in range(3)])
        body = _body_velocity(euler_at_pos, vel)
        for k in range(3):
            state[:, k] = np.interp(t_rates, t_pos, ned[:, k], left=np.nan, right=np.nan)
            state[:, 3 + k] = np.interp(t_rates, t_pos, body[:, k], left=np.nan, right=np.nan)
    return t_rates, state


def _rotor_inputs(ulog, seconds, path, motor_order, v_max, pwm):
    """``(speed_time, speeds rad/s, voltage_time, volts V)``, each pair None if not logged."""
    speed_time = speeds = volt_time = volts = None
    esc = _topic(ulog, "esc_status")
    if esc is not None:
        count = int(np.max(esc.data["esc_count"]))
        order = motor_order or tuple(range(count))
        speeds = np.column_stack([esc.data[f"esc[{i}].esc_rpm"] for i in order]) * (np.pi / 30)
        speed_time = seconds(esc)
    outputs = _topic(ulog, "actuator_outputs")
    if outputs is not None and v_max is not None:
        n = speeds.shape[1] if speeds is not None else len(motor_order or ()) or 4
        order = motor_order or tuple(range(n))
        raw = np.column_stack([outputs.data[f"output[{i}]"] for i in order])
        throttle = np.clip((raw - pwm[0]) / (pwm[1] - pwm[0]), 0.0, 1.0)
        volts, volt_time = v_max * throttle, seconds(outputs)
    if speeds is None and volts is None:
        raise ValueError(
            f"{path}: no esc_status (rotor speeds) and no actuator_outputs with v_max given: "
            "identification needs the rotors' inputs"
        )
    return speed_time, speeds, volt_time, volts


def read_ulog(
    path: str | Path,
    *,
    rate: float = 100.0,
    motor_order: tuple[int, ...] | None = None,
    v_max: float | None = None,
    pwm: tuple[float, float] = (1000.0, 2000.0),
) -> FlightLog:
    """A PX4 ``.ulg`` as a :class:`FlightLog` on a ``rate`` Hz grid (see the module doc).

    ``esc_status`` reports each speed held over its interval, so the log carries neither
    the speeds' variance inside an interval nor their values at the sample instants: a
    speed loop that jitters inside an interval biases kT and the inertia as
    docs/identification.md ("Without them the bias remains") measures.

    Parameters
    ----------
    motor_order : tuple of int, optional
        ``motor_order[i]`` is the PX4 ESC/output index of the vehicle file's rotor ``i``.
    v_max : float, V, optional
        Supply voltage for turning ``actuator_outputs`` into voltages.
    pwm : (float, float)
        PWM of zero and of full throttle (us).
    """
    ulog = _open(path)
    start = min(d.data["timestamp"][0] for d in ulog.data_list)

    def seconds(topic):
        return (topic.data["timestamp"].astype(np.int64) - int(start)) * 1e-6

    state_time, state = _states(ulog, seconds)
    speed_time, speeds, volt_time, volts = _rotor_inputs(
        ulog, seconds, path, motor_order, v_max, pwm
    )
    return resample(
        rate=rate,
        state_time=state_time,
        state=state,
        speed_time=speed_time,
        rotor_speed=speeds,
        voltage_time=volt_time,
        voltage=volts,
        source=str(path),
    )
