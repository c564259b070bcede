"""Brushless DC motor, one per rotor (CONVENTIONS.md, "Motor").

``i = (v - k_e Omega)/R``, ``tau_m = k_tau i``,
``J Omega_dot = tau_m - k_df Omega - Q(Omega)`` with ``Q`` the propeller's drag moment.
"""

from __future__ import annotations

import casadi as ca

__all__ = ["motor_current", "motor_speed_derivative", "steady_state_speed", "voltage_for_speed"]


def motor_current(voltage, speed, k_e, resistance):
    """Winding current (A) at ``voltage`` (V) and rotor speed ``speed`` (rad/s)."""
    return (voltage - k_e * speed) / resistance


def motor_speed_derivative(voltage, speed, load_torque, k_e, k_tau, resistance, k_df, inertia):
    """``Omega_dot`` (rad/s^2) under ``voltage`` (V) against ``load_torque`` (N m)."""
    drive = k_tau * motor_current(voltage, speed, k_e, resistance)
    return (drive - k_df * speed - load_torque) / inertia


def steady_state_speed(voltage, k_e, k_tau, resistance, k_df, k_torque):
    """Rotor speed (rad/s) at which a constant ``voltage`` balances a ``k_torque Omega^2`` load.

    The positive root of ``k_torque W^2 + (k_df + k_tau k_e / R) W - k_tau v / R = 0``,
    written in the cancellation-free form ``2c / (b + sqrt(b^2 + 4 a c))``.
    """
    b = k_df + k_tau * k_e / resistance
    c = k_tau * voltage / resistance
    return 2 * c / (b + ca.sqrt(b**2 + 4 * k_torque * c))


def voltage_for_speed(speed, load_torque, k_e, k_tau, resistance, k_df):
    """Voltage (V) that holds ``speed`` (rad/s) steady against ``load_torque`` (N m)."""
    return k_e * speed + resistance * (k_df * speed + load_torque) / k_tau
