"""The Model: sign consequences of CONVENTIONS.md, hover equilibria, motors, parameter vector."""

import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import rotoropt

PRESETS = rotoropt.preset_names()

# Relative speed-up of the perturbed rotors: small, so the response is the linear one.
BUMP = 0.01


def _xdot(model, speeds, x=None) -> np.ndarray:
    x = np.zeros(12) if x is None else x
    return np.asarray(model.dynamics(x, speeds), dtype=float).ravel()


def _oracle_rates_dot(model, speeds) -> np.ndarray:
    """I^-1 M at rest, M from CONVENTIONS.md's moment formulas typed in numpy."""
    v = model.vehicle
    moment = np.zeros(3)
    for rotor, w in zip(v.rotors, speeds, strict=True):
        t, q = rotor.propeller.k_thrust * w**2, rotor.propeller.k_torque * w**2
        moment += [
            -rotor.arm * math.sin(rotor.angle) * t,
            rotor.arm * math.cos(rotor.angle) * t,
            -rotor.spin * q,
        ]
    return np.linalg.solve(v.inertia_matrix, moment)


def _bumped(model, selected) -> np.ndarray:
    speeds = rotoropt.analysis.hover_rotor_speeds(model)
    return np.where(selected, speeds * (1 + BUMP), speeds)


@pytest.mark.parametrize("name", PRESETS)
def test_sign_consequences(models, name):
    model = models(name)
    x_front, y_right = model.rotor_positions[:, 0], model.rotor_positions[:, 1]
    cw = np.array(model.spin) > 0
    cases = {
        # selected rotors, index of the derivative, its required sign
        "front rotors faster pitch the nose up": (x_front > 1e-9, 10, +1),
        "right rotors faster roll left": (y_right > 1e-9, 9, -1),
        "clockwise rotors faster yaw counter-clockwise": (cw, 11, -1),
        "all rotors faster climb (w_dot < 0, z down)": (np.ones(model.n_rotors, bool), 5, -1),
    }
    for what, (selected, index, sign) in cases.items():
        assert selected.any(), what
        speeds = _bumped(model, selected)
        xdot = _xdot(model, speeds)
        assert np.sign(xdot[index]) == sign, f"{name}: {what}: xdot[{index}] = {xdot[index]}"
        if index >= 9:
            # The magnitude too, against the conventions' formulas (rounding only).
            np.testing.assert_allclose(
                xdot[9:12], _oracle_rates_dot(model, speeds), rtol=1e-9, atol=1e-12
            )


@pytest.mark.parametrize("name", PRESETS)
def test_hover_is_an_equilibrium(models, name):
    model = models(name)
    # Exact balance: the residual is rounding of m g (~1e-15 relative).
    assert np.max(np.abs(_xdot(model, rotoropt.analysis.hover_rotor_speeds(model)))) < 1e-9


@settings(max_examples=10, deadline=None)
@given(st.sampled_from(PRESETS), st.floats(-math.pi, math.pi), st.floats(-50, 50))
def test_hover_at_any_yaw_and_position(models, name, psi, offset):
    model = models(name)
    x = np.zeros(12)
    x[0:3] = [offset, -offset, 2 * offset]
    x[8] = psi
    assert np.max(np.abs(_xdot(model, rotoropt.analysis.hover_rotor_speeds(model), x))) < 1e-9


@pytest.mark.parametrize("name", PRESETS)
def test_hover_with_motors_at_the_hold_voltage(models, name):
    model = models(name)
    omega = rotoropt.analysis.hover_rotor_speeds(model)
    _, _, thrust, torque = model.wrench(np.zeros(12), omega, np.zeros(3))
    volts = np.asarray(model.hold_voltage(omega, torque)).ravel()
    assert np.all((volts > 0) & (volts < model.v_max))
    x = np.concatenate([np.zeros(12), omega])
    xdot = np.asarray(model.dynamics_motors(x, volts)).ravel()
    # Rigid body: rounding of m g. Rotor speeds: rounding of k_tau i / J, i.e. of the
    # ~1e3-1e5 rad/s^2 terms that cancel, so 1e-9 absolute is still far below any drift.
    assert np.max(np.abs(xdot)) < 1e-9
    # Per-rotor thrust and the electrical outputs (independent oracles).
    k_thrust = np.array([r.propeller.k_thrust for r in model.vehicle.rotors])
    np.testing.assert_allclose(np.asarray(thrust).ravel(), k_thrust * omega**2, rtol=1e-12)
    current, power = model.electrical(x, volts)
    current = np.asarray(current).ravel()
    for i, rotor in enumerate(model.vehicle.rotors):
        m = rotor.motor
        expected = (volts[i] - m.k_e * omega[i]) / m.resistance
        assert current[i] == pytest.approx(expected, rel=1e-12)  # rounding only
        # At steady speed the motor torque balances the propeller: k_tau i = k_df W + kQ W^2.
        load = m.k_df * omega[i] + rotor.propeller.k_torque * omega[i] ** 2
        assert m.torque_constant * current[i] == pytest.approx(load, rel=1e-9)
    assert float(power) == pytest.approx(float(volts @ current), rel=1e-12)


def test_dynamics_param_at_nominal_p_equals_dynamics(models):
    model = models("hummingbird")
    rng = np.random.default_rng(7)
    p0 = model.parameters.values
    for _ in range(5):
        x = rng.uniform(-1, 1, 12)
        omega = rotoropt.analysis.hover_rotor_speeds(model) * rng.uniform(0.8, 1.2, 4)
        wind = rng.uniform(-3, 3, 3)
        a = np.asarray(model.dynamics_param(x, omega, wind, p0))
        b = np.asarray(model.dynamics_wind(x, omega, wind))
        np.testing.assert_allclose(a, b, rtol=1e-14, atol=1e-14)  # the same expression
    xm = np.concatenate([rng.uniform(-1, 1, 12), rotoropt.analysis.hover_rotor_speeds(model)])
    v = np.full(4, 5.0)
    np.testing.assert_allclose(
        np.asarray(model.dynamics_motors_param(xm, v, np.zeros(3), p0)),
        np.asarray(model.dynamics_motors(xm, v)),
        rtol=1e-14,
        atol=1e-14,
    )


@pytest.mark.parametrize("name", PRESETS)
def test_derivative_of_w_dot_with_respect_to_mass(models, name):
    model = models(name)
    sym = model.symbol
    p = sym.sym("p", len(model.parameters.names))
    omega = rotoropt.analysis.hover_rotor_speeds(model)
    w_dot = model.dynamics_param(ca.DM.zeros(12), omega, ca.DM.zeros(3), p)[5]
    gradient = ca.Function("g", [p], [ca.jacobian(w_dot, p)])
    dw_dp = np.asarray(gradient(model.parameters.values)).ravel()
    # w_dot = -T/m + g, so dw_dot/dm = T/m^2 with T = m g at hover.
    thrust, mass = model.vehicle.weight, model.vehicle.mass
    assert dw_dp[model.parameters.index("mass")] == pytest.approx(thrust / mass**2, rel=1e-12)
    assert dw_dp[model.parameters.index("gravity")] == pytest.approx(1.0, rel=1e-12)
    # and dw_dot/dk_thrust[i] = -Omega_i^2 / m
    for i in range(model.n_rotors):
        k = model.parameters.index(f"k_thrust[{i}]")
        assert dw_dp[k] == pytest.approx(-(omega[i] ** 2) / mass, rel=1e-12)


def test_names_and_shapes(models):
    model = models("hexacopter")
    assert model.state_names == ("x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r")
    assert model.motor_state_names[12:] == tuple(f"Omega_{i}" for i in range(1, 7))
    assert model.dynamics.size1_out(0) == 12
    assert model.dynamics_motors.size1_out(0) == 18
    assert model.allocation.shape == (4, 6)
    assert model.dynamics.name_in() == ["x", "omega"]
