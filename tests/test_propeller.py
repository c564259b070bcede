"""Propellers: the quadratic law and the blade-element/momentum (BEMT) solve."""

import dataclasses
import math

import casadi as ca
import numpy as np
import pytest

import rotoropt
from rotoropt.analysis._figure_of_merit import figure_of_merit
from rotoropt.physics import bemt_rotor, quadratic_thrust, quadratic_torque
from rotoropt.physics._propeller import prandtl_tip_loss, tip_loss_area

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
    omega = rotoropt.analysis.hover_rotor_speeds(model)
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


# ------------------------------------------------------------------ Prandtl tip loss
@pytest.mark.parametrize(
    ("decay", "expected"),
    # exp(-f) = cos(pi F / 2): F = 2/3, 1/2, 1/3 where exp(-f) = 1/2, sqrt(2)/2, sqrt(3)/2.
    [(0.5, 2 / 3), (math.sqrt(2) / 2, 0.5), (math.sqrt(3) / 2, 1 / 3)],
)
@pytest.mark.parametrize(("blades", "fraction"), [(2, 0.9), (3, 0.95), (5, 0.97)])
def test_prandtl_factor_matches_its_closed_form(decay, expected, blades, fraction):
    """F = (2/pi) arccos(exp(-f)), f = B (1 - r) / (2 r sin phi): pick phi so that exp(-f) is
    a value whose arccos is known exactly, and the factor must be that fraction."""
    f = -math.log(decay)
    phi = math.asin(blades * (1 - fraction) / (2 * fraction * f))
    # Closed-form values against a few double operations: 1e-14.
    assert float(prandtl_tip_loss(blades, fraction, phi)) == pytest.approx(expected, rel=1e-14)
    # Descent flips the inflow angle; the wake's sheet spacing, hence F, is the same.
    assert float(prandtl_tip_loss(blades, fraction, -phi)) == pytest.approx(expected, rel=1e-14)


def test_prandtl_factor_limits():
    assert float(prandtl_tip_loss(2, 1.0, 0.1)) == 0.0  # no lift at the tip
    # Inboard, arccos(x) = pi/2 - x - x^3/6 ... gives 1 - F = (2/pi) exp(-f) to O(exp(-3f));
    # here f = 2 * 0.5 / (2 * 0.5 * sin 0.05) = 20. 1e-5: 1 - F ~ 1e-9 is computed as the
    # difference of two numbers near 1, so it keeps only ~7 significant digits.
    f = 1 / math.sin(0.05)
    loss = 1 - float(prandtl_tip_loss(2, 0.5, 0.05))
    assert loss == pytest.approx(2 / math.pi * math.exp(-f), rel=1e-5)
    assert float(prandtl_tip_loss(2, 0.9, 0.0)) == 1.0  # no inflow: sheets infinitely close


def test_tip_loss_area_matches_adaptive_quadrature(bemt):
    """The effective area A - int (1 - F) 2 pi r dr against scipy's adaptive quad of the
    closed-form factor, at a hover-like and a climbing inflow."""
    from scipy.integrate import quad

    _, geometry, _ = bemt
    tip = geometry.diameter / 2
    for speed, axial in ((500.0, 4.0), (500.0, 9.0)):

        def deficit(r, speed=speed, axial=axial):
            phi = math.atan2(axial, speed * r)
            f = geometry.blades * (tip - r) / (2 * r * abs(math.sin(phi)))
            return (1 - 2 / math.pi * math.acos(math.exp(-f))) * 2 * math.pi * r

        reference = (
            math.pi * tip**2 - quad(deficit, geometry.root_cutout * tip, tip, epsabs=1e-14)[0]
        )
        # The substituted 16-node rule reaches ~1e-9 of the disc area (module comment).
        assert float(tip_loss_area(geometry, speed, axial)) == pytest.approx(reference, rel=1e-8)


def test_tip_loss_raises_induced_velocity_and_lowers_figure_of_merit(bemt):
    """With the factor, hover momentum balance is T = 2 rho A_eff v_i^2: the induced velocity
    is sqrt(T / (2 rho A_eff)) with A_eff from the solved inflow, and less of the shaft power
    is ideal power."""
    _, geometry, _ = bemt
    lossy = dataclasses.replace(geometry, tip_loss=True)
    speed = 500.0
    plain_t, plain_q, _ = _loads(bemt_rotor(geometry), speed, 0.0)
    thrust, torque, induced = _loads(bemt_rotor(lossy), speed, 0.0)
    area = float(tip_loss_area(lossy, speed, induced))
    assert induced == pytest.approx(math.sqrt(thrust / (2 * geometry.air_density * area)), rel=ROOT)
    disc = math.pi * (geometry.diameter / 2) ** 2
    assert 0.8 < area / disc < 0.97  # measured 0.907; a 2-blade rotor at C_T ~ 0.01

    def merit(t, q):
        return t**1.5 / math.sqrt(2 * geometry.air_density * disc) / (q * speed)

    assert merit(thrust, torque) < merit(plain_t, plain_q)


def test_figure_of_merit_is_ideal_over_shaft_power_from_the_motor(models):
    """FM from the propeller loads equals ideal power over the shaft power the motor delivers
    at the trim, k_tau i Omega - k_df Omega^2 (the motor's side of the energy balance)."""
    for lossy in (False, True):
        vehicle = models("bemt-quad").vehicle
        if lossy:
            rotors = tuple(
                dataclasses.replace(
                    r,
                    propeller=dataclasses.replace(
                        r.propeller,
                        geometry=dataclasses.replace(r.propeller.geometry, tip_loss=True),
                    ),
                )
                for r in vehicle.rotors
            )
            vehicle = vehicle.replace(rotors=rotors)
        model = rotoropt.Model(vehicle)
        merit = figure_of_merit(model)
        hover = rotoropt.trim(model)
        geometry = vehicle.rotors[0].propeller.geometry
        motor = vehicle.rotors[0].motor
        omega = hover.rotor_speed
        shaft = motor.torque_constant * hover.current * omega - motor.k_df * omega**2
        disc = math.pi * (geometry.diameter / 2) ** 2
        ideal = hover.thrust**1.5 / math.sqrt(2 * geometry.air_density * disc)
        # hover_rotor_speeds (allocation) and the trim agree to the trim tolerance.
        np.testing.assert_allclose(merit, ideal / shaft, rtol=1e-9)
        assert np.all((merit > 0.4) & (merit < 0.85))  # measured 0.819, 0.780 with tip loss


def test_figure_of_merit_is_undefined_without_a_diameter(models):
    assert np.all(np.isnan(figure_of_merit(models("fly_uneven_quad"))))


def test_quadratic_figure_of_merit_is_its_calibration(models):
    """With a diameter, a quadratic rotor's hover FM is kT^1.5 / (kQ sqrt(2 rho A)),
    whatever the speed."""
    model = models("hummingbird")
    prop = model.vehicle.rotors[0].propeller
    area = math.pi * (prop.diameter / 2) ** 2
    expected = prop.k_thrust**1.5 / (prop.k_torque * math.sqrt(2 * prop.air_density * area))
    # Closed form against the model's thrust and torque at hover: rounding only.
    np.testing.assert_allclose(figure_of_merit(model), expected, rtol=1e-12)
