"""The MPCs' model of the actuator: ``fly``'s closed speed loop as a first-order lag.

``fly`` (with motor dynamics) does not set the rotor speeds the MPC asks for: it
feeds the command ``Omega_c`` to the PID's speed loop, ``v = v_hold(Omega_c) + K
slope(Omega_c) (Omega_c - Omega)`` clipped to ``[0, v_max]`` (``speed_loop_voltage``
of the PID's law), and the motors follow with a lag. Linearised at hover the
loop is a first-order lag of time constant ``tau_cl = tau / (1 + K)``, ``tau`` the
motor time constant (the motor pole of :func:`rotoropt.linearize` with
``inputs="voltage"``). In relative speed-squared deviations ``s = Omega^2 /
Omega_h^2 - 1`` (the MPCs' inputs) the same holds to first order:
``ds/dt = (s_c - s) / tau_cl``.

The lag is only linear while the voltage stays inside ``[0, v_max]``; outside, the
motor coasts (no active braking) or runs at full voltage and is much slower than
``tau_cl``. The MPCs therefore also keep the loop's voltage, linearised at hover as
``v = v_h + a_c s_c + a_s s``, inside its range. With ``s`` inside the rotor box the
rows can always be met (see :meth:`ActuatorLag.voltage_rows`), so they are hard
constraints.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from rotoropt.analysis._linearise import linearize
from rotoropt.analysis._trim import Trim
from rotoropt.model import N_BODY_STATES, ROTOR_SPEEDS
from rotoropt.model._model import Model

__all__ = ["ActuatorLag", "actuator_lag", "speed_loop_gain"]


@dataclass(frozen=True, eq=False)
class ActuatorLag:
    """The closed speed loop at hover, in relative speed-squared deviations (per rotor)."""

    gain: float
    """Speed-loop gain ``K`` (the speed loop's, ``motor_p`` of the PID gains), dimensionless."""
    motor_time_constant: np.ndarray
    """Open-loop motor time constants ``tau`` (n,) s, from the voltage linearisation."""
    time_constant: np.ndarray
    """Closed-loop time constants ``tau_cl = tau / (1 + K)`` (n,) s."""
    voltage_hover: np.ndarray
    """Hover voltage ``v_h`` (n,) V."""
    voltage_max: np.ndarray
    """Supply voltage ``v_max`` (n,) V."""
    command_slope: np.ndarray
    """``a_c = dv/ds_c`` at hover (n,) V."""
    speed_slope: np.ndarray
    """``a_s = dv/ds`` at hover (n,) V (negative: the feedback)."""

    def continuous(self) -> tuple[np.ndarray, np.ndarray]:
        """``(A_s, B_s)`` (n, n) of ``ds/dt = A_s s + B_s s_c``."""
        rate = 1.0 / self.time_constant
        return -np.diag(rate), np.diag(rate)

    def voltage_rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(a_c, a_s, low, high)``: the rows ``low <= a_c s_c + a_s s <= high`` (n,) that
        keep the linearised loop voltage in ``[0, v_max]``.

        For every ``s`` in the rotor box some ``s_c`` in the box meets them (``a_c >
        |a_s|``, ``v_max > v_h > 0``), and the lag keeps ``s`` in the box (``s_{k+1}``
        lies between ``s_k`` and ``s_c,k``), so they can be hard QP rows.
        """
        low = -self.voltage_hover
        high = self.voltage_max - self.voltage_hover
        return self.command_slope, self.speed_slope, low, high


def speed_loop_gain(motor_time_constant: np.ndarray, dt: float) -> float:
    """The speed loop's gain ``K`` that :func:`rotoropt.fly` uses without gains.

    ``K = clip(tau / (5 dt) - 1, 0, 10)``, ``tau`` the slowest motor's open-loop time
    constant at hover (s) and ``dt`` the physics step (s): the closed loop
    ``tau / (1 + K)`` stays five physics steps slow. This is the rule of the PID's default
    gains (``motor_p``); the MPC keeps its own copy so that it does not depend on the PID,
    and ``tests/test_mpc_gain_source.py`` checks that both give the same gain.
    """
    tau = float(np.max(motor_time_constant))
    return float(np.clip(tau / (5 * dt) - 1, 0.0, 10.0))


def actuator_lag(
    model: Model, trim: Trim, *, gain: float | None = None, dt: float = 1e-3
) -> ActuatorLag:
    """The speed-loop lag of ``model`` at the hover ``trim``.

    Parameters
    ----------
    model : Model
    trim : Trim
        The hover operating point (:func:`rotoropt.trim`).
    gain : float, optional
        Speed-loop gain ``K``; :func:`speed_loop_gain` (what :func:`rotoropt.fly` uses
        without gains) when omitted.
    dt : float, s
        Physics step the default gain is derived for.
    """
    if gain is not None and not (math.isfinite(gain) and gain >= 0):
        raise ValueError(f"speed-loop gain = {gain!r}: must be finite and >= 0")
    n = model.n_rotors
    motors = linearize(model, trim, inputs="voltage")
    # The rotor-speed rows of the motor linearisation: dOmega_i/dt = -Omega_i / tau_i + ...
    poles = np.diag(np.asarray(motors.A)[ROTOR_SPEEDS, ROTOR_SPEEDS])
    if not np.all(poles < 0):
        raise ValueError(f"{model.vehicle.name}: motor poles {poles} are not all stable")
    tau = -1.0 / poles
    if gain is None:
        gain = speed_loop_gain(tau, dt)
    # Loop voltage as in fly: v = v_hold(Oc) + K slope(Oc) (Oc - Omega), from the model's
    # hold voltage at zero airspeed (the same as fly's speed loop).
    sym = ca.SX if model.symbol is ca.SX else ca.MX
    omega = sym.sym("omega", n)
    torque = model.wrench(ca.DM.zeros(N_BODY_STATES), omega, ca.DM.zeros(3))[3]
    hold = model.hold_voltage(omega, torque)
    inverse = ca.Function("motor_hold", [omega], [hold, ca.diag(ca.jacobian(hold, omega))])
    s_c, s = sym.sym("s_c", n), sym.sym("s", n)
    omega_h = np.asarray(trim.rotor_speed, dtype=float)
    command = omega_h * ca.sqrt(1 + s_c)
    v_hold, slope = inverse(command)
    volts = v_hold + gain * slope * (command - omega_h * ca.sqrt(1 + s))
    jac = ca.Function("loop_voltage_jac", [s_c, s], [volts, ca.jacobian(volts, s_c),
                                                     ca.jacobian(volts, s)])  # fmt: skip
    v_h, j_c, j_s = (np.asarray(v, dtype=float) for v in jac(np.zeros(n), np.zeros(n)))
    return ActuatorLag(
        gain=float(gain),
        motor_time_constant=tau,
        time_constant=tau / (1.0 + gain),
        voltage_hover=v_h.ravel(),
        voltage_max=np.asarray(model.v_max, dtype=float).ravel(),
        command_slope=np.diag(j_c).copy(),
        speed_slope=np.diag(j_s).copy(),
    )
