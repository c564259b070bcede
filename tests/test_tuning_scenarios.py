"""Tuning scenarios: the defaults, plant factors, and the objective against rotoropt.fly."""

import math

import numpy as np
import pytest

import rotoropt
from rotoropt.pid._law import state_slices
from rotoropt.sim._closed_loop import ClosedLoop
from rotoropt.tuning._flights import _initial_states
from rotoropt.tuning._objective import build_objective
from rotoropt.tuning._scenarios import Scenario, default_scenarios, plant_factors


def test_default_scenarios_cover_every_loop_in_six_flights():
    scenarios = {s.name: s for s in default_scenarios()}
    assert len(scenarios) == 6
    # A 1 m step along the diagonal: both horizontal axes at once, normalised by 1 m.
    diagonal = scenarios["step north-east"]
    assert np.linalg.norm(diagonal.target) == pytest.approx(1.0)
    assert diagonal.target[0] == pytest.approx(diagonal.target[1]) and diagonal.error_scale == 1
    up = scenarios["step up and yaw"]
    assert up.target == (0.0, 0.0, -1.0) and up.yaw == pytest.approx(math.pi / 2)
    assert up.yaw_scale == pytest.approx(math.pi / 2)
    wind = scenarios["gust in steady wind"]
    assert wind.gust is not None and any(wind.wind)
    circle = scenarios["circle"]
    assert circle.reference is not None and circle.track_after == 1.0
    heavy = scenarios["circle, mass +20 %"]
    assert heavy.mismatch.mass_scale == 1.2
    # The fast circle asks more sideways acceleration than the 35 deg tilt limit gives.
    tilt = scenarios["circle at the tilt limit"]
    t = np.array([2.0])
    acceleration = np.asarray(tilt.reference.sample(t).as_array(), float)[0, 6:8]
    assert np.linalg.norm(acceleration) > 1.2 * 9.81 * math.tan(math.radians(35.0))
    # Every scenario flies the preset's own aerodynamics (issue 13, point 4).
    assert all(s.aero for s in scenarios.values())


def test_plant_factors_apply_mismatch_and_drag_switch():
    model = rotoropt.Model(rotoropt.load_vehicle("crazyflie"))
    layout = model.parameters
    heavy = plant_factors(
        model, Scenario("h", mismatch=rotoropt.disturbances.Mismatch(mass_scale=1.2))
    )
    assert heavy[layout.index("mass")] == pytest.approx(1.2)
    assert np.count_nonzero(heavy != 1.0) == 1  # only the mass changes
    calm = plant_factors(model, Scenario("c", aero=False))
    assert calm[layout.index("rotor_drag")] == 0.0
    assert layout.values[layout.index("rotor_drag")] > 0  # the preset has rotor drag


def test_scenario_rejects_bad_values():
    with pytest.raises(ValueError, match="track_after"):
        Scenario("x", track_after=-1.0)
    with pytest.raises(ValueError, match="scale"):
        Scenario("x", scale=0.0)


def test_initial_state_starts_on_the_reference_with_its_feed_forward():
    model = rotoropt.Model(rotoropt.load_vehicle("hummingbird"))
    gains = rotoropt.default_gains(model, dt=2e-3)
    loop = ClosedLoop.for_gains(model, gains, dt=2e-3, log=True)
    path = rotoropt.references.circle(1.0, 5.0, center=(-1.0, 0.0, 0.0), ramp=0.0)
    x0, xc0 = _initial_states(loop, Scenario("c", reference=path), np.ones(model.n_rotors))
    np.testing.assert_allclose(x0[0:3], [0.0, 0.0, 0.0], atol=1e-12)  # circle start point
    acc = path.sample(np.zeros(1)).acceleration[0]
    assert np.linalg.norm(acc) > 1  # ramp 0: full centripetal acceleration at t = 0
    np.testing.assert_allclose(xc0[state_slices(model.n_rotors)["acc_ff_prev"]], acc)


@pytest.mark.parametrize("aero", [True, False])
def test_moving_reference_cost_matches_a_flight(aero):
    """The objective's ITAE on a circle equals the one computed from rotoropt.fly's log."""
    vehicle = rotoropt.load_vehicle("crazyflie")
    model = rotoropt.Model(vehicle)
    gains = rotoropt.default_gains(model, dt=2e-3)
    path = rotoropt.references.circle(1.0, 2.0, center=(-1.0, 0.0, 0.0), ramp=0.5)
    scenario = Scenario("c", reference=path, aero=aero, track_after=0.3, scale=0.05)
    built = build_objective(model, gains, scenarios=(scenario,), duration=1.0)
    tracking = built.evaluate(gains.vector())[2][0]
    flown_model = model if aero else rotoropt.Model(vehicle.replace(aero=rotoropt.vehicle.Aero()))
    flight = rotoropt.fly(flown_model, path, gains=gains, duration=1.0, dt=2e-3)
    t, e = flight.time[1:], flight.position_error[1:] / 0.05
    yaw = np.angle(np.exp(1j * (flight["psi"][1:] - flight["ref_yaw"][1:])))
    weight = np.where(t >= 0.3 - 1e-12, t - 0.3, 0.0)
    expected = np.sum(weight * np.sqrt(e**2 + yaw**2 + 1e-6)) * 2e-3 / 1.0
    # Within a 10 ms outer period the objective moves the reference on by its velocity and
    # acceleration (second-order Taylor), fly samples it exactly: 1 % on this fast circle.
    assert tracking == pytest.approx(expected, rel=1e-2)
