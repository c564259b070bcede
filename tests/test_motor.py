"""BLDC motor: steady-state speed and time constant, through Model.dynamics_motors."""

import numpy as np
import pytest

import rotoropt
from rotoropt.physics import steady_state_speed

# Quadratic-propeller vehicles, one with k_df > 0 and k_tau != k_e (the test file).
VEHICLES = [*rotoropt.preset_names(), "asymmetric"]


def _closed_form_speed(rotor, voltage: float) -> float:
    """Positive root of k_tau (v - k_e W)/R = k_df W + kQ W^2, solved with numpy."""
    m, kq = rotor.motor, rotor.propeller.k_torque
    roots = np.roots([kq, m.k_df + m.torque_constant * m.k_e / m.resistance,
                      -m.torque_constant * voltage / m.resistance])  # fmt: skip
    return float(roots[roots > 0][0].real)


def _linear_time_constant(rotor, speed: float) -> float:
    m, kq = rotor.motor, rotor.propeller.k_torque
    return m.rotor_inertia / (m.torque_constant * m.k_e / m.resistance + m.k_df + 2 * kq * speed)


@pytest.mark.parametrize("name", VEHICLES)
def test_steady_state_speed_at_constant_voltage(models, name):
    # The vehicle climbs freely here; without a diameter its rotor load stays k_torque Omega^2,
    # the load of the closed form.
    model = models(f"{name}:no-diameter")
    rotor = model.vehicle.rotors[0]
    voltage = 0.6 * rotor.motor.v_max
    target = _closed_form_speed(rotor, voltage)
    tau = _linear_time_constant(rotor, target)
    x0 = np.zeros(12 + model.n_rotors)  # rotors at rest, the vehicle free to fall or climb
    dt = tau / 20
    result = rotoropt.simulate(
        model, x0, np.full(model.n_rotors, voltage), duration=40 * tau, dt=dt, motors=True
    )
    speeds = result.final_state[12:]
    # After 40 time constants the transient is e^-40 ~ 4e-18: only rounding remains.
    np.testing.assert_allclose(speeds, target, rtol=1e-9)
    # The model's own closed form and Omega_max agree with the numpy root.
    m = rotor.motor
    own = float(
        steady_state_speed(
            voltage, m.k_e, m.torque_constant, m.resistance, m.k_df, rotor.propeller.k_torque
        )
    )
    assert own == pytest.approx(target, rel=1e-12)
    assert model.omega_max[0] == pytest.approx(_closed_form_speed(rotor, m.v_max), rel=1e-12)


@pytest.mark.parametrize("name", VEHICLES)
def test_time_constant_matches_the_linearised_one(models, name):
    # The step makes the vehicle climb; without a diameter the load stays k_torque Omega^2.
    model = models(f"{name}:no-diameter")
    omega = rotoropt.analysis.hover_rotor_speeds(model)
    _, _, _, torque = model.wrench(np.zeros(12), omega, np.zeros(3))
    hold = np.asarray(model.hold_voltage(omega, torque)).ravel()
    step = 1.002 * hold  # a 0.2 % voltage step: small enough for the linear response
    rotor = model.vehicle.rotors[0]
    final = _closed_form_speed(rotor, step[0])
    tau = _linear_time_constant(rotor, omega[0])
    dt = tau / 400
    x0 = np.concatenate([np.zeros(12), omega])
    result = rotoropt.simulate(model, x0, step, duration=3 * tau, dt=dt, motors=True)
    rise = (result["Omega_1"] - omega[0]) / (final - omega[0])
    # Time of the 1 - 1/e (63.2 %) rise, interpolated between samples.
    t63 = float(np.interp(1 - np.exp(-1), rise, result.time))
    # The time constant changes by the relative speed step (~0.1 %) across the step, and the
    # interpolation error is ~(dt/tau)^2: 0.5 % covers both with margin.
    assert t63 == pytest.approx(tau, rel=5e-3)
    assert np.all(np.diff(rise) >= 0) and rise[-1] == pytest.approx(1 - np.exp(-3), abs=2e-3)
