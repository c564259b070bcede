"""Trim: exact equilibria in hover, climb, forward flight, turns and wind; limits and errors."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

import rotoropt
from rotoropt import trim
from rotoropt.analysis import FlightCondition, Trimmer
from rotoropt.errors import TrimError

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def models():
    return {name: rotoropt.Model(rotoropt.load_vehicle(name)) for name in rotoropt.preset_names()}


@pytest.fixture(scope="module")
def bemt_model():
    return rotoropt.Model(rotoropt.load_vehicle(DATA / "bemt_quad_trim.toml"))


def _xdot(model, point):
    return np.asarray(model.dynamics_wind(point.state, point.rotor_speed, point.wind)).ravel()


@pytest.mark.parametrize("name", rotoropt.preset_names())
def test_hover_is_exact_and_fast(models, name):
    model = models[name]
    point = trim(model)
    # Newton from the minimum-norm hover speeds converges in one or two steps.
    assert point.iterations <= 2
    # An equilibrium to rounding: |xdot| at the level of double precision times g.
    assert point.residual < 1e-9
    assert np.max(np.abs(_xdot(model, point))) < 1e-9
    # The weight is carried by the rotors and the trim is level.
    np.testing.assert_allclose(point.total_thrust, model.vehicle.weight, rtol=1e-12)
    np.testing.assert_allclose(point.state[6:8], 0.0, atol=1e-12)
    assert point.power > 0 and np.all(point.voltage < model.v_max)
    assert point.active_limits == ()


@pytest.mark.parametrize("yaw", [0.3, -2.0, math.pi])
def test_hover_at_any_yaw(models, yaw):
    model = models["hummingbird"]
    level = trim(model)
    point = trim(model, yaw=yaw)
    assert point.state[8] == pytest.approx(yaw)
    # Yaw changes nothing at hover without wind: same speeds to rounding.
    np.testing.assert_allclose(point.rotor_speed, level.rotor_speed, rtol=1e-12)


def test_power_and_voltage_consistent_with_model(models):
    model = models["racer-5in"]
    point = trim(model)
    current, power = model.electrical(point.x_motors, point.voltage)
    np.testing.assert_allclose(np.asarray(current).ravel(), point.current, rtol=1e-12)
    assert point.power == pytest.approx(float(power), rel=1e-12)
    # At the steady voltage the motor equation holds: no speed change.
    omega_dot = np.asarray(model.dynamics_motors(point.x_motors, point.voltage)).ravel()[12:]
    np.testing.assert_allclose(omega_dot, 0.0, atol=1e-6)  # rad/s^2, ~1e-12 of |Omega|/tau


@pytest.mark.parametrize("name", ["hexacopter", "tarot-t18"])
def test_multirotor_minimum_power_hover_is_symmetric(models, name):
    point = trim(models[name])
    # Power is convex in each rotor's thrust, so sharing it equally is the unique minimum.
    np.testing.assert_allclose(point.rotor_speed, point.rotor_speed.mean(), rtol=1e-9)
    assert point.solver == "newton-kkt"


def test_minimum_power_newton_matches_ipopt(models):
    trimmer = Trimmer(models["hexacopter"])
    condition = FlightCondition(forward=6.0, turn_radius=-12.0)
    newton = trimmer.solve(condition)
    # Upper speed bounds far above the solution send the same problem to IPOPT instead.
    ipopt = trimmer.solve(condition, omega_upper=np.full(6, 1e5))
    assert ipopt.solver == "ipopt"
    np.testing.assert_allclose(newton.rotor_speed, ipopt.rotor_speed, rtol=1e-7)  # IPOPT tol 1e-10
    assert newton.power <= ipopt.power * (1 + 1e-9)


def test_forward_flight_pitches_into_the_wind_of_motion(models):
    model = models["hummingbird"]
    north = trim(model, forward=8.0)
    # Drag must be balanced by tilting the thrust forward: nose down, no roll, steady.
    assert north.pitch < -math.radians(5)
    assert abs(north.roll) < 1e-9
    assert north.residual < 1e-9
    np.testing.assert_allclose(north.state_rate[:3], [8.0, 0.0, 0.0], atol=1e-15)
    east = trim(model, forward=8.0, heading=math.pi / 2)
    assert east.state[8] == pytest.approx(math.pi / 2)
    # The vehicle faces its track, so the attitude relative to it is the same.
    assert east.pitch == pytest.approx(north.pitch, rel=1e-9)
    # Sideways flight (yaw 0, heading east) rolls right instead: phi > 0 towards +y.
    side = trim(model, forward=8.0, heading=math.pi / 2, yaw=0.0)
    assert side.roll > math.radians(5)


def test_power_rises_with_speed_at_high_speed(models):
    trimmer = Trimmer(models["hummingbird"])
    powers = [trimmer.solve(FlightCondition(forward=v)).power for v in (10.0, 15.0, 20.0)]
    # Quadratic body drag dominates at speed: the power curve is rising there.
    assert powers[0] < powers[1] < powers[2]


def test_no_drag_means_no_tilt(models):
    point = trim(models["racer-5in"], forward=10.0)
    np.testing.assert_allclose(point.state[6:8], 0.0, atol=1e-12)
    np.testing.assert_allclose(point.state[3:6], [10.0, 0.0, 0.0], atol=1e-12)


def test_climb_with_blade_element_rotors_needs_more_speed(bemt_model):
    hover = trim(bemt_model)
    climb = trim(bemt_model, climb=3.0)
    descent = trim(bemt_model, climb=-1.0)
    assert climb.residual < 1e-9 and descent.residual < 1e-9
    # Axial inflow lowers the blade angle of attack: more speed for the same thrust.
    assert np.all(climb.rotor_speed > hover.rotor_speed * 1.03)
    assert np.all(descent.rotor_speed < hover.rotor_speed)
    assert climb.state_rate[2] == pytest.approx(-3.0)
    assert climb.state[5] == pytest.approx(-3.0)  # level: body w is -climb
    np.testing.assert_allclose(climb.total_thrust, bemt_model.vehicle.weight, rtol=1e-9)


def test_climb_with_quadratic_rotors_changes_nothing(models):
    model = models["racer-5in"]
    np.testing.assert_allclose(
        trim(model, climb=2.0).rotor_speed, trim(model).rotor_speed, rtol=1e-12
    )


@pytest.mark.parametrize(("speed", "radius"), [(6.0, 10.0), (8.0, -15.0)])
def test_coordinated_turn_bank_and_rates(models, speed, radius):
    point = trim(models["racer-5in"], forward=speed, turn_radius=radius)  # no drag
    phi, theta = point.roll, point.pitch
    # Drag-free coordinated turn: tan(phi) = V^2 / (g R), signed with the turn direction.
    assert math.tan(phi) == pytest.approx(speed**2 / (9.81 * radius), rel=1e-9)
    psi_dot = speed / radius
    # Body rates are R_nb [0, 0, psi_dot]; with psi = 0 that is [-s_theta, s_phi c_theta,
    # c_phi c_theta] psi_dot.
    expected = psi_dot * np.array(
        [-math.sin(theta), math.sin(phi) * math.cos(theta), math.cos(phi) * math.cos(theta)]
    )
    np.testing.assert_allclose(point.state[9:12], expected, atol=1e-12)
    assert point.state_rate[8] == pytest.approx(psi_dot)
    assert point.residual < 1e-9


def test_wind_hover_equals_flying_against_still_air(models):
    model = models["hummingbird"]
    in_wind = trim(model, wind=(5.0, 0.0, 0.0))  # air moving north at 5 m/s
    flying = trim(model, forward=5.0, heading=math.pi, yaw=0.0)  # 5 m/s south in still air
    # Same air-relative velocity, same yaw: same tilt and rotor speeds.
    np.testing.assert_allclose(in_wind.state[6:8], flying.state[6:8], atol=1e-12)
    np.testing.assert_allclose(in_wind.rotor_speed, flying.rotor_speed, rtol=1e-10)
    # The hovering vehicle leans into the wind: nose up against a wind from behind.
    assert in_wind.pitch > 0
    np.testing.assert_allclose(in_wind.state_rate[:3], 0.0, atol=1e-15)


def test_cannot_lift_itself_gives_the_numbers(models):
    vehicle = models["racer-5in"].vehicle.replace(mass=10.0)
    with pytest.raises(TrimError, match=r"needs [\d.]+ N .* at most [\d.]+ N at v_max = 16.8 V"):
        trim(vehicle)


def test_multirotor_too_heavy_gives_the_numbers(models):
    vehicle = models["hexacopter"].vehicle.replace(mass=8.0)
    with pytest.raises(TrimError, match=r"rotor \d needs .* at most [\d.]+ N at v_max = 12.6 V"):
        trim(vehicle)


def test_turn_beyond_thrust_is_refused(models):
    with pytest.raises(TrimError, match=r"roll [\d.]+ deg.*at most"):
        trim(models["hummingbird"], forward=15.0, turn_radius=3.0)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"turn_radius": 5.0}, "positive forward speed"),
        ({"forward": 3.0, "turn_radius": 0.0}, "non-zero radius"),
        ({"forward": 3.0, "turn_radius": 5.0, "wind": (1, 0, 0)}, "not a steady state"),
        ({"forward": math.nan}, "finite"),
        ({"wind": (1.0, 2.0)}, "three NED components"),
    ],
)
def test_bad_conditions(models, options, message):
    with pytest.raises(TrimError, match=message):
        trim(models["hummingbird"], **options)


def test_failed_rotor_bound_and_active_limits(models):
    trimmer = Trimmer(models["hexacopter"])
    upper = trimmer.model.omega_max.copy()
    upper[0] = 0.0
    point = trimmer.solve(FlightCondition(), omega_upper=upper)
    assert point.rotor_speed[0] == pytest.approx(0.0, abs=1e-3)  # IPOPT's bound push, rad/s
    assert "Omega_1 = 0" in point.active_limits
    assert point.residual < 1e-8  # IPOPT constr_viol_tol 1e-11 in scaled units


def test_to_dict_keys_and_result_is_frozen(models):
    point = trim(models["crazyflie"])
    d = point.to_dict()
    for key in ("state", "rotor_speed", "voltage", "current", "thrust", "power"):
        assert key in d
    assert len(d["state"]) == 12 and len(d["rotor_speed"]) == 4
    assert point.x_motors.shape == (16,)
    with pytest.raises(dataclasses.FrozenInstanceError):
        point.power = 0.0


def test_repeated_trims_reuse_the_problems_and_give_the_same_answer():
    """trim(model) builds its CasADi problems once per model (Model.derived); the second
    call must return exactly the first call's numbers, whatever was solved in between."""
    model = rotoropt.Model(rotoropt.load_vehicle("hexacopter"))
    first = rotoropt.trim(model, forward=3.0)
    trimmer = model.derived("trimmer", lambda: None)
    rotoropt.trim(model, climb=1.0)
    again = rotoropt.trim(model, forward=3.0)
    assert model.derived("trimmer", lambda: None) is trimmer
    np.testing.assert_array_equal(again.state, first.state)
    np.testing.assert_array_equal(again.rotor_speed, first.rotor_speed)


@pytest.fixture(scope="module")
def bemt_quad():
    return rotoropt.Model(rotoropt.load_vehicle(DATA / "bemt-quad.toml"))


@pytest.mark.parametrize("descent", [18.0, 25.0])
def test_windmilling_descent_is_refused_at_the_lower_voltage_limit(bemt_quad, descent):
    """Beyond ~17 m/s the air drives the test rotor (windmill-brake state): holding the speed
    would need a negative voltage (current back into the supply), so no trim exists."""
    with pytest.raises(TrimError, match=r"needs v = -[0-9.]+ V .*below the lower limit v >= 0"):
        trim(bemt_quad, climb=-descent)


@pytest.mark.parametrize("descent", [14.0, 16.0])
def test_vortex_ring_descent_is_a_trim_error_naming_the_condition(bemt_quad, descent):
    """At 14-16 m/s the inflow solve has no momentum-theory root (vortex-ring state)."""
    with pytest.raises(TrimError, match=rf"climbing at -{descent:g} m/s.*vortex-ring"):
        trim(bemt_quad, climb=-descent)


@pytest.mark.parametrize("name", rotoropt.preset_names())
def test_every_trim_keeps_the_voltage_in_range(models, name):
    """Hover, climb, descent and forward flight: 0 <= v <= v_max on every rotor."""
    model = models[name]
    for options in ({}, {"climb": 3.0}, {"climb": -3.0}, {"forward": 8.0}):
        point = trim(model, **options)
        assert np.all(point.voltage >= 0) and np.all(point.voltage <= model.v_max)
