"""One test per erratum of the seed article (CONVENTIONS.md, "Errata"): the corrected term."""

import math

import numpy as np
import pytest

import rotoropt
from rotoropt.physics import rotation_body_from_inertial

# Angles where every sine and cosine differs, so a swapped angle cannot pass by accident.
PHI, THETA, PSI = 0.3, -0.4, 1.1


def test_erratum_1_rotation_matrix_third_column():
    r = np.asarray(rotation_body_from_inertial(PHI, THETA, PSI))
    # Entry (2,3) is s(phi) c(theta), not the article's s(psi) c(theta).
    assert r[1, 2] == pytest.approx(math.sin(PHI) * math.cos(THETA), rel=1e-14)
    assert abs(r[1, 2] - math.sin(PSI) * math.cos(THETA)) > 0.4
    # Entry (3,3) is c(phi) c(theta), not c(psi) c(theta).
    assert r[2, 2] == pytest.approx(math.cos(PHI) * math.cos(THETA), rel=1e-14)
    assert abs(r[2, 2] - math.cos(PSI) * math.cos(THETA)) > 0.4


def test_erratum_1_z_dot_uses_the_same_entries(models):
    # The article's own z_dot row: z_dot = -s(theta) u + s(phi) c(theta) v + c(phi) c(theta) w.
    model = models("racer-5in")
    x = np.zeros(12)
    x[3:9] = [1.0, 2.0, -0.5, PHI, THETA, PSI]
    z_dot = np.asarray(model.dynamics(x, np.zeros(4))).ravel()[2]
    u, v, w = x[3:6]
    expected = (
        -math.sin(THETA) * u
        + math.sin(PHI) * math.cos(THETA) * v
        + math.cos(PHI) * math.cos(THETA) * w
    )
    assert z_dot == pytest.approx(expected, rel=1e-14)


def _at_mass(model, x, omega, mass):
    p = model.parameters.values.copy()
    p[model.parameters.index("mass")] = mass
    return np.asarray(model.dynamics_param(x, omega, np.zeros(3), p)).ravel()


def test_erratum_2_velocity_equation_is_force_over_mass(models):
    # Level, no rates: u_dot = F_x/m (body drag), w_dot - g = F_z/m (thrust). Doubling m
    # halves both; the article's m/F would double them.
    model = models("hummingbird")  # has body drag
    x = np.zeros(12)
    x[3] = 5.0  # m/s forward, so the drag force is along -b1
    omega = rotoropt.analysis.hover_rotor_speeds(model)
    m, g = model.vehicle.mass, model.vehicle.gravity
    one, two = _at_mass(model, x, omega, m), _at_mass(model, x, omega, 2 * m)
    assert one[3] < 0
    assert two[3] == pytest.approx(one[3] / 2, rel=1e-12)
    assert two[5] - g == pytest.approx((one[5] - g) / 2, rel=1e-12)
    force, _, _, _ = model.wrench(x, omega, np.zeros(3))
    assert one[3] == pytest.approx(float(force[0]) / m, rel=1e-12)


def test_erratum_3_gravity_down_thrust_along_minus_b3(models):
    model = models("racer-5in")  # no aero: the only force is thrust
    g, m = model.vehicle.gravity, model.vehicle.mass
    # Rotors stopped, level: the body accelerates down (+z in NED) at g.
    xdot = np.asarray(model.dynamics(np.zeros(12), np.zeros(4))).ravel()
    assert xdot[5] == pytest.approx(g, rel=1e-15)
    # At a random state: w_dot = -T/m + g c(phi) c(theta) + q u - p v.
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = rng.uniform(-1, 1, 12)
        omega = rng.uniform(500, 1500, 4)
        k_thrust = np.array([r.propeller.k_thrust for r in model.vehicle.rotors])
        thrust = float(k_thrust @ omega**2)
        u, v = x[3], x[4]
        phi, theta, p, q = x[6], x[7], x[9], x[10]
        expected = -thrust / m + g * math.cos(phi) * math.cos(theta) + q * u - p * v
        w_dot = np.asarray(model.dynamics(x, omega)).ravel()[5]
        assert w_dot == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_erratum_4_allocation_is_four_by_n_with_a_yaw_row(models):
    model = models("hexacopter")
    a = model.allocation
    assert a.shape == (4, 6)
    k_torque = np.array([r.propeller.k_torque for r in model.vehicle.rotors])
    np.testing.assert_allclose(a[3], -np.array(model.spin) * k_torque, rtol=1e-15)
    # No square inverse for p = 6, but bounded least squares gives any feasible wrench.
    with pytest.raises(rotoropt.errors.AllocationError, match="has no inverse"):
        rotoropt.analysis.allocation_inverse(model)
    wanted = [model.vehicle.weight, 0.0, 0.0, 0.05]
    np.testing.assert_allclose(rotoropt.analysis.allocate(model, wanted).wrench, wanted, atol=1e-9)
    # sqrt(A^-1 D) of a wrench that needs negative Omega^2 would be NaN; the bounds give 0.
    omega = rotoropt.analysis.allocate(model, [0.0, 0.0, 0.0, 0.05]).omega
    assert np.all(np.isfinite(omega)) and np.all(omega >= 0)


def test_erratum_5_omega_is_the_body_rate_vector(models):
    model = models("racer-5in")
    assert model.state_names[9:12] == ("p", "q", "r")
    # Tilted, a pure body yaw rate r: Euler rates differ from [p, q, r] (W != identity).
    x = np.zeros(12)
    x[6:9] = [PHI, THETA, PSI]
    x[11] = 1.0
    euler_dot = np.asarray(model.dynamics(x, np.zeros(4))).ravel()[6:9]
    expected = [
        math.cos(PHI) * math.tan(THETA),
        -math.sin(PHI),
        math.cos(PHI) / math.cos(THETA),
    ]
    np.testing.assert_allclose(euler_dot, expected, rtol=1e-14)
    # and the transport term -omega x v uses the body rates: u_dot gets -(q w - r v).
    x = np.zeros(12)
    x[3:6] = [0.0, 2.0, 0.0]
    x[11] = 0.5
    u_dot = np.asarray(model.dynamics(x, np.zeros(4))).ravel()[3]
    assert u_dot == pytest.approx(0.5 * 2.0, rel=1e-14)  # -(q w - r v) = r v


def test_erratum_6_rotor_momentum_enters_the_euler_equation():
    """The article's omega_dot = I^-1 (M - omega x I omega) is rotor_inertia=False; the
    corrected equation adds -I^-1 (omega x sum_i spin_i J_i Omega_i b3)."""
    vehicle = rotoropt.load_vehicle("racer-5in")
    corrected = rotoropt.Model(vehicle)
    article = rotoropt.Model(vehicle, rotor_inertia=False)
    x = np.zeros(12)
    x[6:12] = [PHI, THETA, PSI, 1.2, -0.7, 0.4]
    omega = rotoropt.analysis.hover_rotor_speeds(corrected) * np.array([1.1, 0.95, 1.05, 0.9])
    rates = x[9:12]
    inertia = vehicle.inertia_matrix
    moment = np.asarray(corrected.wrench(x, omega, np.zeros(3))[1], dtype=float).ravel()
    expected_article = np.linalg.solve(inertia, moment - np.cross(rates, inertia @ rates))
    h = np.array([0.0, 0.0, sum(r.spin * r.motor.rotor_inertia * w
                                for r, w in zip(vehicle.rotors, omega, strict=True))])  # fmt: skip
    got_article = np.asarray(article.dynamics(x, omega), dtype=float).ravel()[9:12]
    got = np.asarray(corrected.dynamics(x, omega), dtype=float).ravel()[9:12]
    # Rates of order 1-100 rad/s^2 against the same few operations typed here: 1e-12.
    np.testing.assert_allclose(got_article, expected_article, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(
        got - got_article, -np.linalg.solve(inertia, np.cross(rates, h)), rtol=1e-10, atol=1e-12
    )
    assert np.linalg.norm(got - got_article) > 1e-3  # the correction is not negligible here
