"""Propellers: the quadratic law and the blade-element/momentum (BEMT) solve."""

import math

import casadi as ca
import numpy as np
import pytest

import rotoropt
from rotoropt.physics import bemt_rotor, quadratic_thrust, quadratic_torque

# The rootfinder stops at a 1e-10 N residual on thrusts of ~1-20 N.
ROOT = 1e-9


@pytest.fixture(scope="module")
def bemt(models):
    model = models("bemt-quad")
    geometry = model.vehicle.rotors[0].propeller.geometry
    return bemt_rotor(geometry), geometry, model


def _loads(fun, speed, climb):
    thrust, torque, induced = fun(speed, climb)
    return float(thrust), float(torque), float(induced)


def _hover_induced(thrust, geometry):
    area = math.pi * (geometry.diameter / 2) ** 2
    return math.sqrt(thrust / (2 * geometry.air_density * area))


def test_quadratic_law():
    assert float(quadratic_thrust(1.1e-5, 500.0)) == pytest.approx(2.75)
    assert float(quadratic_torque(1.6e-7, 500.0)) == pytest.approx(0.04)


def test_zero_inflow_thrust_scales_with_speed_squared(bemt):
    fun, geometry, _ = bemt
    speeds = [200.0, 450.0, 800.0, 1300.0]
    loads = [_loads(fun, w, 0.0) for w in speeds]
    k_thrust = [t / w**2 for (t, _, _), w in zip(loads, speeds, strict=True)]
    k_torque = [q / w**2 for (_, q, _), w in zip(loads, speeds, strict=True)]
    # Without climb every velocity scales with Omega, so T/Omega^2 is the same at every speed.
    np.testing.assert_allclose(k_thrust, k_thrust[0], rtol=ROOT)
    np.testing.assert_allclose(k_torque, k_torque[0], rtol=ROOT)
    # A 10-inch propeller at ~1e-5 N/(rad/s)^2, and the induced velocity obeys momentum theory.
    assert 3e-6 < k_thrust[0] < 3e-5
    for thrust, _, induced in loads:
        assert induced == pytest.approx(_hover_induced(thrust, geometry), rel=ROOT)


def test_climb_reduces_and_descent_increases_thrust(bemt):
    fun, geometry, _ = bemt
    speed = 600.0
    hover, _, _ = _loads(fun, speed, 0.0)
    v_h = _hover_induced(hover, geometry)
    climbing, _, _ = _loads(fun, speed, 2.0)
    descending, _, _ = _loads(fun, speed, -3 * v_h)
    assert climbing < hover < descending
    # Monotonic in climb speed within the normal working state.
    thrusts = [_loads(fun, speed, c)[0] for c in (0.0, 1.0, 2.0, 4.0)]
    assert np.all(np.diff(thrusts) < 0)


def test_fast_descent_is_in_the_windmill_brake_state(bemt):
    # A fixed-pitch propeller's thrust grows in descent, so the windmill-brake root (net flow
    # up through the disc) exists for this rotor only beyond ~4.3 v_h (found by scanning
    # the residual); at 5 v_h the solve must land on it.
    fun, geometry, _ = bemt
    speed = 600.0
    hover, _, _ = _loads(fun, speed, 0.0)
    v_h = _hover_induced(hover, geometry)
    thrust, torque, induced = _loads(fun, speed, -5 * v_h)
    assert -5 * v_h + induced < 0
    assert thrust > hover
    assert torque < 0  # the air drives the rotor (windmilling)
    area = math.pi * (geometry.diameter / 2) ** 2
    momentum = 2 * geometry.air_density * area * induced * abs(-5 * v_h + induced)
    assert thrust == pytest.approx(momentum, rel=ROOT)


@pytest.mark.parametrize("climb", [0.0, 2.0, -16.0, -26.7])
def test_thrust_gradient_matches_finite_differences(bemt, climb):
    fun, _, _ = bemt
    speed, climb_sym = ca.MX.sym("speed"), ca.MX.sym("climb")
    thrust = fun(speed, climb_sym)[0]
    jac = ca.jacobian(thrust, ca.vertcat(speed, climb_sym))
    grad = ca.Function("grad", [speed, climb_sym], [jac])
    w = 700.0
    ad = np.asarray(grad(w, climb)).ravel()
    h_w, h_c = 0.05, 0.002
    fd = [
        (_loads(fun, w + h_w, climb)[0] - _loads(fun, w - h_w, climb)[0]) / (2 * h_w),
        (_loads(fun, w, climb + h_c)[0] - _loads(fun, w, climb - h_c)[0]) / (2 * h_c),
    ]
    # Central differences: truncation ~h^2 T'''/6 (measured < 2e-7 relative at these steps)
    # and rootfinder noise ~1e-10 N / h (< 1e-7 of the derivatives, ~1e-2 N/(rad/s), ~1 N/(m/s)).
    np.testing.assert_allclose(ad, fd, rtol=1e-6)


def test_bemt_vehicle_hovers(bemt):
    fun, _, model = bemt
    assert model.symbol is ca.MX
    omega = rotoropt.hover_rotor_speeds(model)
    # The model's static coefficients are those of the solve at zero inflow.
    thrust, _, _ = _loads(fun, omega[0], 0.0)
    assert thrust == pytest.approx(model.vehicle.weight / 4, rel=ROOT)
    xdot = np.asarray(model.dynamics(np.zeros(12), omega)).ravel()
    # Residual = rootfinder tolerance / mass.
    assert np.max(np.abs(xdot)) < 1e-8
    # Climbing at 2 m/s (w < 0 in z-down body axes) lowers the thrust through the model too.
    x = np.zeros(12)
    x[5] = -2.0
    _, _, climbing, _ = model.wrench(x, omega, np.zeros(3))
    assert np.all(np.asarray(climbing).ravel() < thrust)
