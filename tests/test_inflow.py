"""Rotor torque outside hover: momentum theory (Glauert) around the hover calibration.

Checks against closed forms of momentum theory, an independent root solve (scipy), the power
balance of a trimmed level flight, and the shape of the empirical descent closure.
"""

import math
from importlib import resources

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

import rotoropt
from rotoropt.physics._inflow import _flow_residual, induced_ratio

_MU2, _ETA = ca.SX.sym("mu2"), ca.SX.sym("eta")
_RATIO = ca.Function("ratio", [_MU2, _ETA], [induced_ratio(_MU2, _ETA)])
_RATIO_JACOBIAN = ca.Function(
    "ratio_jacobian", [_MU2, _ETA], [ca.jacobian(induced_ratio(_MU2, _ETA), _ETA)]
)
_W = ca.SX.sym("w")
_RESIDUAL = ca.Function("residual", [_W, _MU2, _ETA], [_flow_residual(_W, _MU2, _ETA)])


def _ratio(mu2: float, eta: float) -> float:
    return float(_RATIO(mu2, eta))


def _hover_induced(model, thrust: np.ndarray) -> np.ndarray:
    """v_h = sqrt(T / (2 rho A)) from the vehicle file's diameter and density (m/s)."""
    props = [r.propeller for r in model.vehicle.rotors]
    area = np.array([math.pi * p.diameter**2 / 4 for p in props])
    rho = np.array([p.air_density for p in props])
    return np.sqrt(thrust / (2 * rho * area))


def _loads(model, state, omega):
    force, moment, thrust, torque = (
        np.asarray(a, float).ravel() for a in model.wrench(state, omega, np.zeros(3))
    )
    return force, moment, thrust, torque


@pytest.mark.parametrize("name", rotoropt.preset_names())
def test_hover_torque_is_exactly_the_calibration(models, name):
    model = models(name)
    assert model.momentum_rotors == tuple(range(model.n_rotors))  # every preset has a diameter
    omega = rotoropt.analysis.hover_rotor_speeds(model) * np.linspace(0.7, 1.3, model.n_rotors)
    _, moment, _, torque = _loads(model, np.zeros(12), omega)
    # Still air: lambda = 1 exactly (the Newton start is the root), so no rounding at all.
    np.testing.assert_array_equal(torque, model.k_torque * omega**2)
    assert moment[2] == pytest.approx(-np.dot(model.spin, torque), rel=1e-12)


@settings(max_examples=25, deadline=None)
@given(climb=st.floats(0.0, 25.0), scale=st.floats(0.5, 1.5))
def test_ideal_climb_power(models, climb, scale):
    # Axial climb of a level disc, no drag: dP = T (v_c/2 + sqrt(v_c^2/4 + v_h^2) - v_h).
    model = models("hummingbird")
    omega = scale * rotoropt.analysis.hover_rotor_speeds(model)
    state = np.zeros(12)
    state[5] = -climb  # w < 0: moving up (FRD)
    _, _, thrust, torque = _loads(model, state, omega)
    v_h = _hover_induced(model, thrust)
    ideal = thrust * (climb / 2 + np.sqrt(climb**2 / 4 + v_h**2) - v_h)
    extra = torque * omega - model.k_torque * omega**3
    # Newton from the exact axial start: the root from the first step; rounding of T v_h.
    np.testing.assert_allclose(extra, ideal, rtol=1e-12, atol=1e-12 * thrust.max() * v_h.max())


@settings(max_examples=25, deadline=None)
@given(speed=st.floats(0.1, 40.0))
def test_induced_power_falls_with_forward_speed_as_glauert_predicts(models, speed):
    # Level disc moving horizontally (eta = 0): lambda^4 + mu^2 lambda^2 = 1, so
    # v_i/v_h = sqrt((sqrt(mu^4 + 4) - mu^2) / 2), which falls towards v_h / mu.
    model = models("hummingbird")
    omega = rotoropt.analysis.hover_rotor_speeds(model)
    state = np.zeros(12)
    state[3] = speed
    induced, hover, axial = (np.asarray(a).ravel() for a in model.inflow(state, omega, 0))
    mu2 = (speed / hover) ** 2
    expected = hover * np.sqrt((np.sqrt(mu2**2 + 4) - mu2) / 2)
    np.testing.assert_allclose(induced, expected, rtol=1e-12)
    np.testing.assert_array_equal(axial, 0.0)
    slower = state.copy()
    slower[3] = 0.9 * speed
    assert np.all(np.asarray(model.inflow(slower, omega, 0)[0]).ravel() > induced)
    assert np.all(induced < hover)


@pytest.mark.parametrize("speed", [3.0, 8.0, 15.0])
def test_level_flight_shaft_power_balance(models, speed):
    # In steady level flight the force balance dotted with the velocity gives
    # -w sum T = -F_drag . v (gravity does no work), and rates are zero, so every rotor has
    # v_perp = -w: sum T v_perp is the power the drag dissipates. With the torque model,
    # sum Q Omega = sum (k_Q Omega^3 - T v_h) + sum T v_i + sum T v_perp identically.
    model = models("hummingbird")
    point = rotoropt.trim(model, forward=speed)
    x, omega = point.state, point.rotor_speed
    force, _, thrust, torque = _loads(model, x, omega)
    induced, hover, axial = (np.asarray(a).ravel() for a in model.inflow(x, omega, 0))
    drag = force + np.array([0.0, 0.0, thrust.sum()])
    drag_power = -drag @ x[3:6]
    shaft = torque @ omega
    parts = (model.k_torque @ omega**3 - thrust @ hover) + thrust @ induced + thrust @ axial
    assert shaft == pytest.approx(parts, rel=1e-12)
    # Trim residual < 1e-9 (N, N m): the balance holds to that, times the speed.
    assert thrust @ axial == pytest.approx(drag_power, rel=1e-9)
    assert drag_power > 0 and np.all(axial > 0)  # propulsive: air flows down through the disc
    # v_i is Glauert's root (eta > 0), found independently with scipy.
    np.testing.assert_allclose(hover, _hover_induced(model, thrust), rtol=1e-12)
    v_par2 = x[3] ** 2 + x[4] ** 2
    for k in range(model.n_rotors):

        def glauert(v, k=k):
            return v - hover[k] ** 2 / math.sqrt(v_par2 + (axial[k] + v) ** 2)

        root = brentq(glauert, 1e-9, 2 * hover[k], xtol=1e-15)
        assert induced[k] == pytest.approx(root, rel=1e-10)
    # Energy: the battery pays for the shaft power and the motor losses, and the shaft pays
    # for the drag (the model before issue 12 gave 125 W electrical against 157 W of drag
    # at 24 m/s).
    assert point.power > shaft > drag_power


@settings(max_examples=200, deadline=None)
@given(
    mu=st.one_of(st.floats(0.0, 3.0), st.floats(0.0, 1e3)),
    eta=st.one_of(st.floats(-4.0, 4.0), st.floats(-1e3, 1e3)),
)
def test_newton_converges_everywhere(mu, eta):
    lam = _ratio(mu**2, eta)
    # Converged to rounding: the residual is in units of v_h, |w| up to 1e3.
    assert abs(float(_RESIDUAL(eta + lam, mu**2, eta))) < 1e-12 * max(1.0, abs(eta))
    assert 0 < lam <= 1 / math.sqrt(mu**2 + (eta + lam) ** 2) * (1 + 1e-12) + 1e-12


@settings(max_examples=60, deadline=None)
@given(mu=st.floats(0.0, 2.5), eta=st.floats(-6.0, 3.0))
def test_one_root_everywhere(mu, eta):
    # The residual w - eta - lambda(w) changes sign once on a fine grid of w (the root is in
    # (eta, eta + 1/mu] and lambda <= 1/sqrt(0.33) < 2 where the closure acts).
    w = np.linspace(eta - 1e-9, eta + 4.0, 8001)
    r = np.asarray(_RESIDUAL(ca.DM(w).T, mu**2, eta)).ravel()
    assert np.count_nonzero(np.diff(np.sign(r)) != 0) == 1


def test_closure_is_monotone_with_margin():
    # eta(w) = w - lambda(w) at mu = 0 with the closure fully on (eta <= -0.2). The residual
    # is w - eta - lambda(w), so d eta/dw is its w-derivative. A positive slope makes the root
    # single and bounds the Newton step; the module docstring quotes the margin 0.14.
    w = ca.SX.sym("w")
    slope = ca.Function("slope", [w], [ca.jacobian(_flow_residual(w, 0, -1.0), w)])
    grid = np.linspace(-6, 6, 24001)
    assert np.asarray(slope(ca.DM(grid).T)).min() > 0.14


def test_closure_follows_leishman_and_the_momentum_branches():
    kappa, k = 1.15, (-1.125, -1.372, -1.718, -0.655)
    for eta in np.linspace(-2.0, 0.0, 41):
        leishman = (kappa + sum(c * eta ** (j + 1) for j, c in enumerate(k))) / kappa
        assert abs(_ratio(0.0, eta) - leishman) < 0.14
    for eta in np.linspace(-0.21, 5.0, 50):  # normal working state: exact momentum theory
        assert _ratio(0.0, eta) == pytest.approx(-eta / 2 + math.sqrt(eta**2 / 4 + 1), rel=1e-12)
    for eta in np.linspace(-20.0, -2.06, 50):  # windmill brake: exact momentum theory
        assert _ratio(0.0, eta) == pytest.approx(-eta / 2 - math.sqrt(eta**2 / 4 - 1), rel=1e-10)


def test_smooth_through_the_vortex_ring():
    # lambda and its exact derivative change by at most (largest slope or curvature) x step
    # between neighbours of a fine grid: a jump between roots (O(1) in lambda) or a kink
    # (O(1) in the slope) would break this. Leishman's curve drops steeply past the peak,
    # so at mu = 0 the slope reaches 5.4 and the curvature ~120 (per v_h).
    step = 1e-3
    eta = np.arange(-3.0, 1.0, step)
    for mu in (0.0, 0.3, 0.8):
        lam = np.asarray(_RATIO(mu**2, ca.DM(eta).T)).ravel()
        slope = np.asarray(_RATIO_JACOBIAN(mu**2, ca.DM(eta).T)).ravel()
        assert np.all(lam > 0) and np.all(np.isfinite(slope))
        assert np.abs(np.diff(lam)).max() < 6 * step
        assert np.abs(np.diff(slope)).max() < 130 * step
        # The exact derivative is the derivative: central differences, error ~ h^2 x 1e4.
        h = 1e-6
        up = np.asarray(_RATIO(mu**2, ca.DM(eta + h).T)).ravel()
        down = np.asarray(_RATIO(mu**2, ca.DM(eta - h).T)).ravel()
        np.testing.assert_allclose(slope, (up - down) / (2 * h), atol=1e-6)


def test_rotor_without_diameter_keeps_quadratic_torque(models):
    model = models("hummingbird:no-diameter")
    assert model.momentum_rotors == ()
    omega = rotoropt.analysis.hover_rotor_speeds(model)
    state = np.zeros(12)
    state[3], state[5] = 6.0, -2.0
    _, _, _, torque = _loads(model, state, omega)
    np.testing.assert_array_equal(torque, model.k_torque * omega**2)


def test_climb_costs_power_in_the_trim(models):
    model = models("hummingbird")
    hover = rotoropt.trim(model)
    climb = rotoropt.trim(model, climb=3.0)
    old = rotoropt.trim(models("hummingbird:no-diameter"), climb=3.0)
    # Ideal momentum theory at the hover thrust: a lower bound of the extra electrical power
    # (drag adds thrust, and profile and motor losses make electrical > shaft power).
    thrust = model.vehicle.weight / model.n_rotors
    v_h = float(_hover_induced(model, np.full(model.n_rotors, thrust))[0])
    ideal = model.n_rotors * thrust * (1.5 + math.sqrt(1.5**2 + v_h**2) - v_h)
    assert climb.power - hover.power > ideal
    # Before issue 12 only the thrust added by vertical drag cost power.
    assert old.power - hover.power < ideal / 2


def _preset_text(name: str) -> str:
    return (resources.files("rotoropt.vehicle") / "presets" / f"{name}.toml").read_text("utf-8")


def test_vehicle_file_diameter_and_density(tmp_path):
    raw = _preset_text("hummingbird")
    assert "diameter = 0.20" in raw
    vehicle = rotoropt.load_vehicle("hummingbird")
    prop = vehicle.rotors[0].propeller
    assert (prop.diameter, prop.air_density, prop.geometry) == (0.2, 1.225, None)
    thin = tmp_path / "thin.toml"
    thin.write_text(raw.replace("diameter = 0.20", "diameter = 0.20\nair_density = 1.0"))
    thin_model = rotoropt.Model(rotoropt.load_vehicle(thin))
    omega = rotoropt.analysis.hover_rotor_speeds(thin_model)
    _, hover, _ = thin_model.inflow(np.zeros(12), omega, 0)
    thrust = thin_model.k_thrust * omega**2
    np.testing.assert_allclose(
        np.asarray(hover).ravel(), np.sqrt(thrust / (2 * 1.0 * math.pi * 0.01))
    )
    bad = tmp_path / "bad.toml"
    bad.write_text(raw.replace("diameter = 0.20", "diameter = -0.2"))
    with pytest.raises(
        rotoropt.errors.VehicleError, match=r"rotors\[0\]\.propeller\.diameter = -0\.2"
    ):
        rotoropt.load_vehicle(bad)


def test_show_says_which_power_model(capsys, tmp_path):
    from rotoropt.cli import main

    assert main(["show", "hummingbird"]) == 0
    out = capsys.readouterr().out
    assert out.count("rotor power: momentum theory") == 1
    path = tmp_path / "no-diameter.toml"
    path.write_text(_preset_text("hummingbird").replace("diameter = 0.20\n", ""))
    assert main(["show", str(path)]) == 0
    out = capsys.readouterr().out
    assert out.count("no propeller diameter, so the torque is k_torque Omega^2") == 1
