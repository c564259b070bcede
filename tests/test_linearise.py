"""Linearisation: exact Jacobians against python-control's own linearize and a hand-derived
hover Jacobian; named signals; input choices; discretisation; bad input."""

import dataclasses
import math
import warnings

import control
import numpy as np
import pytest
import scipy.linalg

import rotoropt
from rotoropt import linearize, trim
from rotoropt.errors import NonEquilibriumWarning


@pytest.fixture(scope="module")
def hummingbird():
    return rotoropt.Model(rotoropt.load_vehicle("hummingbird"))


@pytest.fixture(scope="module")
def racer():
    return rotoropt.Model(rotoropt.load_vehicle("racer-5in"))


def _nlsys(model, wind, *, motors=False):
    """The same model as a python-control nlsys (numeric calls of Model's Functions)."""
    f = model.dynamics_motors_wind if motors else model.dynamics_wind
    n_x = 12 + model.n_rotors if motors else 12

    def update(t, x, u, params):
        return np.asarray(f(x, u, wind), dtype=float).ravel()

    return control.nlsys(update, None, states=n_x, inputs=model.n_rotors, outputs=n_x)


@pytest.mark.parametrize(
    "condition",
    [{}, {"forward": 8.0}, {"forward": 6.0, "turn_radius": 9.0}, {"wind": (2.0, -3.0, 0.5)}],
)
def test_matches_python_control_linearize(hummingbird, condition):
    point = trim(hummingbird, **condition)
    exact = linearize(hummingbird, point)
    fd = control.linearize(_nlsys(hummingbird, point.wind), point.state, point.rotor_speed)
    # python-control uses forward differences with eps = 1e-6: error ~ eps * |f''| ~ 1e-5.
    np.testing.assert_allclose(exact.A, fd.A, atol=2e-5)
    np.testing.assert_allclose(exact.B, fd.B, atol=2e-5)


def test_motors_match_python_control_linearize(racer):
    point = trim(racer, forward=5.0)
    exact = linearize(racer, point, inputs="voltage")
    fd = control.linearize(_nlsys(racer, point.wind, motors=True), point.x_motors, point.voltage)
    # Motor rows have |A| ~ 1e2; forward differences keep ~1e-6 relative accuracy there.
    np.testing.assert_allclose(exact.A, fd.A, atol=1e-4 * np.abs(exact.A).max())
    np.testing.assert_allclose(exact.B, fd.B, atol=1e-4 * np.abs(exact.B).max())


def test_hover_jacobian_by_hand(racer):
    """Racer: no drag, diagonal inertia, rotors in the body plane."""
    model = racer
    vehicle = model.vehicle
    point = trim(model)
    system = linearize(model, point)
    a, b = np.asarray(system.A), np.asarray(system.B)
    g, m = vehicle.gravity, vehicle.mass
    i_xx, i_yy, i_zz = np.diag(vehicle.inertia_matrix)
    idx = {name: k for k, name in enumerate(system.state_labels)}
    # Exact Jacobians: entries agree to rounding of the model's own arithmetic.
    tol = 1e-12
    expected_a = np.zeros((12, 12))
    for pos, vel in (("x", "u"), ("y", "v"), ("z", "w")):
        expected_a[idx[pos], idx[vel]] = 1.0
    for angle, rate in (("phi", "p"), ("theta", "q"), ("psi", "r")):
        expected_a[idx[angle], idx[rate]] = 1.0
    expected_a[idx["u"], idx["theta"]] = -g  # du/dtheta = -g
    expected_a[idx["v"], idx["phi"]] = g  # dv/dphi = +g
    np.testing.assert_allclose(a, expected_a, atol=tol * g)
    omega = point.rotor_speed
    for i, rotor in enumerate(vehicle.rotors):
        k_t, k_q = rotor.propeller.k_thrust, rotor.propeller.k_torque
        y_i, x_i = rotor.arm * math.sin(rotor.angle), rotor.arm * math.cos(rotor.angle)
        column = b[:, i]
        assert column[idx["w"]] == pytest.approx(-2 * k_t * omega[i] / m, rel=1e-12)
        assert column[idx["p"]] == pytest.approx(-2 * k_t * y_i * omega[i] / i_xx, rel=1e-12)
        assert column[idx["q"]] == pytest.approx(2 * k_t * x_i * omega[i] / i_yy, rel=1e-12)
        assert column[idx["r"]] == pytest.approx(-2 * rotor.spin * k_q * omega[i] / i_zz, rel=1e-12)
        others = [k for k in range(12) if k not in (idx["w"], idx["p"], idx["q"], idx["r"])]
        np.testing.assert_allclose(column[others], 0.0, atol=1e-15)


def test_names_and_output_matrices(hummingbird):
    point = trim(hummingbird)
    system = linearize(hummingbird, point)
    assert system.state_labels == list(rotoropt.model.STATE_NAMES)
    assert system.output_labels == list(rotoropt.model.STATE_NAMES)
    assert system.input_labels == ["Omega_1", "Omega_2", "Omega_3", "Omega_4"]
    np.testing.assert_array_equal(system.C, np.eye(12))
    np.testing.assert_array_equal(system.D, np.zeros((12, 4)))
    motors = linearize(hummingbird, point, inputs="voltage")
    assert motors.state_labels[12:] == ["Omega_1", "Omega_2", "Omega_3", "Omega_4"]
    assert motors.input_labels == ["v_1", "v_2", "v_3", "v_4"]
    wrench = linearize(hummingbird, point, inputs="wrench")
    assert wrench.input_labels == ["T", "M_x", "M_y", "M_z"]


@pytest.mark.parametrize("name", ["hummingbird", "hexacopter"])
def test_wrench_inputs_act_on_one_axis_each(name):
    model = rotoropt.Model(rotoropt.load_vehicle(name))
    system = linearize(model, trim(model), inputs="wrench")
    b = np.asarray(system.B)
    idx = {n: k for k, n in enumerate(system.state_labels)}
    inertia = model.vehicle.inertia_matrix
    # Thrust T accelerates along -b3 at 1/m per newton; the moments give I^-1 M.
    assert b[idx["w"], 0] == pytest.approx(-1 / model.vehicle.mass, rel=1e-9)
    rates = [idx["p"], idx["q"], idx["r"]]
    np.testing.assert_allclose(b[rates, 1:], np.linalg.inv(inertia), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(b[rates, 0], 0.0, atol=1e-9)  # thrust makes no moment


def test_wrench_chain_rule_matches_rotor_speed_model(hummingbird):
    point = trim(hummingbird, forward=5.0)
    speeds = linearize(hummingbird, point)
    wrench = linearize(hummingbird, point, inputs="wrench")
    allocation = hummingbird.allocation
    d_omega = np.diag(1 / (2 * point.rotor_speed)) @ np.linalg.inv(allocation)
    np.testing.assert_allclose(wrench.B, np.asarray(speeds.B) @ d_omega, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(wrench.A, speeds.A, atol=0)


def test_discrete_is_zero_order_hold_of_continuous(hummingbird):
    point = trim(hummingbird, forward=4.0)
    dt = 0.01
    continuous = linearize(hummingbird, point, inputs="voltage")
    discrete = linearize(hummingbird, point, inputs="voltage", discrete_dt=dt)
    assert discrete.dt == dt
    assert discrete.state_labels == continuous.state_labels
    n, m = continuous.B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = continuous.A, continuous.B
    expm = scipy.linalg.expm(block * dt)
    # Both are matrix exponentials of the same data: agreement to rounding.
    np.testing.assert_allclose(discrete.A, expm[:n, :n], atol=1e-12)
    np.testing.assert_allclose(discrete.B, expm[:n, n:], atol=1e-12)
    # Eigenvalues map as z = exp(s dt).
    s = np.sort_complex(np.linalg.eigvals(continuous.A))
    z = np.sort_complex(np.linalg.eigvals(discrete.A))
    np.testing.assert_allclose(np.sort_complex(np.exp(s * dt)), z, atol=1e-12)


def test_blade_element_model_linearises():
    model = rotoropt.Model(rotoropt.load_vehicle("tests/data/bemt_quad_trim.toml"))
    point = trim(model, climb=2.0)
    exact = linearize(model, point)
    fd = control.linearize(_nlsys(model, point.wind), point.state, point.rotor_speed)
    # Through the inflow rootfinder (implicit function theorem) vs forward differences.
    np.testing.assert_allclose(exact.A, fd.A, atol=1e-4)
    np.testing.assert_allclose(exact.B, fd.B, atol=1e-4)
    # Axial inflow lowers thrust as the vehicle rises faster: vertical motion is damped.
    assert exact.A[5, 5] < 0


@pytest.mark.parametrize("dt", [0.0, -0.01, math.inf, math.nan])
def test_bad_discrete_step(hummingbird, dt):
    point = trim(hummingbird)
    with pytest.raises(ValueError, match=f"discrete_dt = {dt!r}"):
        linearize(hummingbird, point, discrete_dt=dt)


def test_unknown_inputs(hummingbird):
    with pytest.raises(ValueError, match="inputs = 'thrust'"):
        linearize(hummingbird, trim(hummingbird), inputs="thrust")


def test_warns_away_from_equilibrium(hummingbird):
    point = trim(hummingbird)
    off = dataclasses.replace(point, rotor_speed=point.rotor_speed * 1.1)
    with pytest.warns(NonEquilibriumWarning, match=r"\|x_dot - x_dot_trim\| = [\d.]+.*dw/dt"):
        linearize(hummingbird, off)
    # A true trim does not warn, also in forward flight and turns (prescribed rates).
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        linearize(hummingbird, trim(hummingbird, forward=6.0, turn_radius=20.0))
