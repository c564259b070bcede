"""Control allocation: A of CONVENTIONS.md, exact inverse, bounded least squares."""

import math

import numpy as np
import pytest

import rotoropt
from rotoropt.analysis import allocate, allocation_inverse, hover_rotor_speeds
from rotoropt.errors import AllocationError

PRESETS = rotoropt.preset_names()


def _conventions_allocation(vehicle) -> np.ndarray:
    """A typed from CONVENTIONS.md ("Allocation"), an independent oracle."""
    columns = []
    for r in vehicle.rotors:
        kt, kq = r.propeller.k_thrust, r.propeller.k_torque
        columns.append(
            [kt, -kt * r.arm * math.sin(r.angle), kt * r.arm * math.cos(r.angle), -r.spin * kq]
        )
    return np.array(columns).T


@pytest.mark.parametrize("name", PRESETS)
def test_allocation_matrix_matches_conventions(models, name):
    model = models(name)
    a = model.allocation
    assert a.shape == (4, model.n_rotors)
    # Same products in a different order: rounding only, per row scale.
    np.testing.assert_allclose(a, _conventions_allocation(model.vehicle), rtol=1e-12, atol=0)
    # A @ Omega^2 is the model's own wrench (thrust up positive, moments in body axes).
    omega = hover_rotor_speeds(model) * np.linspace(0.9, 1.1, model.n_rotors)
    force, moment, _, _ = model.wrench(np.zeros(12), omega, np.zeros(3))
    wrench = np.concatenate([-np.asarray(force).ravel()[2:], np.asarray(moment).ravel()])
    np.testing.assert_allclose(a @ omega**2, wrench, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("name", [n for n in PRESETS if rotoropt.load_vehicle(n).n_rotors == 4])
def test_inverse_is_exact_for_four_rotors(models, name):
    model = models(name)
    inverse = allocation_inverse(model)
    # Condition numbers ~1e3-1e4 (yaw row ~1e-2 of the thrust row): 1e-12 is rounding.
    np.testing.assert_allclose(inverse @ model.allocation, np.eye(4), rtol=0, atol=1e-11)
    weight = model.vehicle.weight
    wanted = np.array([1.3 * weight, 0.01 * weight * 0.1, -0.02 * weight * 0.1, 0.001])
    squared = inverse @ wanted
    np.testing.assert_allclose(model.allocation @ squared, wanted, rtol=1e-12, atol=1e-15)


def test_inverse_refuses_more_than_four_rotors(models):
    with pytest.raises(AllocationError, match="4 x 6 and has no inverse"):
        allocation_inverse(models("hexacopter"))


@pytest.mark.parametrize("name", ["racer-5in", "hexacopter", "tarot-t18"])
def test_feasible_wrench_is_reproduced_exactly(models, name):
    model = models(name)
    weight = model.vehicle.weight
    arm = model.vehicle.rotors[0].arm
    wanted = np.array([1.2 * weight, 0.02 * weight * arm, -0.03 * weight * arm, 0.0])
    wanted[3] = 0.2 * np.abs(model.allocation[3]).sum() * hover_rotor_speeds(model)[0] ** 2
    result = allocate(model, wanted)
    assert not result.saturated
    # Exact solve: rounding relative to each component's scale.
    np.testing.assert_allclose(result.wrench, wanted, rtol=1e-10, atol=1e-14 * weight)
    np.testing.assert_allclose(model.allocation @ result.omega**2, wanted, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(result.error, 0, atol=1e-10 * weight)
    if model.n_rotors > 4:
        # Minimum norm: Omega^2 has no component in the null space of A.
        null = np.linalg.svd(model.allocation)[2][4:]
        squared = result.omega**2
        assert np.max(np.abs(null @ squared)) < 1e-10 * np.linalg.norm(squared)
        np.testing.assert_allclose(squared, np.linalg.pinv(model.allocation) @ wanted, rtol=1e-9)


@pytest.mark.parametrize("name", ["racer-5in", "hexacopter", "tarot-t18"])
def test_infeasible_wrench_reports_active_limits(models, name):
    model = models(name)
    max_thrust = float(model.k_thrust @ model.omega_max**2)
    result = allocate(model, [2 * max_thrust, 0, 0, 0])
    assert result.at_upper.all() and not result.at_lower.any() and result.saturated
    np.testing.assert_allclose(result.omega, model.omega_max, rtol=1e-9)
    assert result.wrench[0] == pytest.approx(max_thrust, rel=1e-9)
    # A huge yaw moment at hover thrust: some rotors hit a limit, all stay within bounds.
    weight = model.vehicle.weight
    yaw = 10 * np.abs(model.allocation[3]).sum() * model.omega_max[0] ** 2
    result = allocate(model, [weight, 0, 0, yaw])
    assert result.saturated
    assert np.all(result.omega >= 0) and np.all(result.omega <= model.omega_max * (1 + 1e-12))
    assert result.wrench[3] < yaw


def test_negative_thrust_is_clipped_not_nan(models):
    # sqrt(A^-1 D) would need a negative argument (erratum 4): the bounds keep it at zero.
    model = models("racer-5in")
    result = allocate(model, [-1.0, 0, 0, 0])
    assert np.all(np.isfinite(result.omega)) and result.at_lower.all()
    np.testing.assert_array_equal(result.omega, 0.0)


def test_bad_requests(models):
    model = models("racer-5in")
    with pytest.raises(AllocationError, match="not finite"):
        allocate(model, [np.nan, 0, 0, 0])
    with pytest.raises(AllocationError, match="exceeds omega_max"):
        allocate(model, [1, 0, 0, 0], omega_min=100.0, omega_max=50.0)


@pytest.mark.parametrize("name", PRESETS)
def test_hover_rotor_speeds_balance_the_weight(models, name):
    model = models(name)
    omega = hover_rotor_speeds(model)
    vehicle = model.vehicle
    thrust = [r.propeller.k_thrust * w**2 for r, w in zip(vehicle.rotors, omega, strict=True)]
    # Symmetric presets: each rotor carries m g / n (rounding only).
    np.testing.assert_allclose(thrust, vehicle.weight / vehicle.n_rotors, rtol=1e-12)
    assert np.all(omega < model.omega_max)
