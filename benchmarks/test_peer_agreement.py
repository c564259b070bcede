"""Physical agreement of rotoropt with multirotor 0.5.0 and rotorpy 3.0.0 (issue 7).

Needs the bench extra (``pip install -e '.[bench]'``); run with
``python -m pytest benchmarks/test_peer_agreement.py``. Not part of the main
suite (``tests/``), which must not need the peers.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

try:
    import multirotor  # noqa: F401
    import rotorpy  # noqa: F401
except ImportError as error:  # pragma: no cover - a clear message instead of a skip
    raise ImportError(
        "benchmarks/test_peer_agreement.py needs the peers: pip install -e '.[bench]'"
    ) from error

import rotoropt
from benchmarks import agreement, peers

_STATES = np.random.default_rng(7).uniform(
    [-5, -5, -5, -3, -3, -3, -1.0, -1.2, -3, -2, -2, -2],
    [5, 5, 5, 3, 3, 3, 1.0, 1.2, 3, 2, 2, 2],
    size=(5, 12),
)
"""Random states (rad for angles, |theta| < 1.2 rad, away from gimbal lock)."""


def _model(preset: str, *, aero: bool = False) -> rotoropt.Model:
    vehicle = peers.as_peers_model_it(rotoropt.load_vehicle(preset))
    return rotoropt.Model(
        vehicle if aero else vehicle.replace(aero=rotoropt.vehicle.Aero()), rotor_inertia=False
    )


def _inertial_acceleration_up(model: rotoropt.Model, x, omega) -> tuple[np.ndarray, np.ndarray]:
    """rotoropt's translational and angular accelerations in rotorpy's axes (world z up, FLU)."""
    xdot = np.asarray(model.dynamics(x, omega), dtype=float).ravel()
    r_bn = peers.inertial_from_body(x[6:9])
    accel_ned = r_bn @ (xdot[3:6] + np.cross(x[9:12], x[3:6]))
    return peers.FLIP @ accel_ned, peers.FLIP @ xdot[9:12]


@pytest.mark.parametrize("x", _STATES)
def test_frame_conversions_round_trip(x):
    # Pure frame algebra in float64: a few ulps.
    back = peers.from_rotorpy_state(peers.to_rotorpy_state(x, np.ones(4)))
    assert np.allclose(back, x, rtol=0, atol=1e-12)
    assert np.array_equal(peers.from_multirotor_state(peers.to_multirotor_state(x)), x)


def test_conversion_keeps_altitude_and_climb_rate():
    # A vehicle 2 m above the origin (z_NED = -2) climbing at 1 m/s (w_FRD = -1), level.
    x = np.zeros(12)
    x[2], x[5] = -2.0, -1.0
    state = peers.to_rotorpy_state(x, np.zeros(4))
    assert np.allclose(state["x"], [0, 0, 2]) and np.allclose(state["v"], [0, 0, 1])
    assert np.allclose(peers.to_multirotor_state(x)[[2, 5]], [2, 1])


@pytest.mark.parametrize("preset", ["crazyflie", "hummingbird"])
@pytest.mark.parametrize("x", _STATES)
def test_rotorpy_state_derivative_matches(preset, x):
    model = _model(preset)
    omega = rotoropt.analysis.hover_rotor_speeds(model) * np.array([1.03, 0.98, 1.01, 0.97])
    sim = peers.rotorpy_vehicle(model.vehicle)
    rates = sim.statedot(peers.to_rotorpy_state(x, omega), {"cmd_motor_speeds": omega}, 0.01)
    accel, rates_dot = _inertial_acceleration_up(model, x, omega)
    # Same equations evaluated in two frame conventions: rounding only (1e-12 relative).
    assert np.allclose(rates["vdot"], accel, rtol=1e-11, atol=1e-11)
    assert np.allclose(rates["wdot"], rates_dot, rtol=1e-11, atol=1e-9)


@pytest.mark.parametrize("x", _STATES)
def test_multirotor_state_derivative_matches(x):
    model = _model("tarot-t18")
    omega = rotoropt.analysis.hover_rotor_speeds(model) * np.linspace(0.95, 1.05, 8)
    # dt = 1e-12 makes multirotor round its derivative to 13 decimals, below the tolerance.
    sim = peers.multirotor_vehicle(model.vehicle, dt=1e-12)
    theirs = peers.from_multirotor_state(sim.dxdt_speeds(0.0, peers.to_multirotor_state(x), omega))
    ours = np.asarray(model.dynamics(x, omega), dtype=float).ravel()
    # Same equations, float64 rounding plus the 1e-13 derivative rounding.
    assert np.allclose(theirs, ours, rtol=1e-11, atol=1e-11)


@pytest.mark.parametrize(
    ("preset", "peer"),
    [("crazyflie", "rotorpy"), ("hummingbird", "rotorpy"), ("tarot-t18", "multirotor")],
)
def test_hover_rotor_speeds_agree(preset, peer):
    ours, theirs = agreement.hover_speeds(rotoropt.load_vehicle(preset), peer)
    # Both solve the same linear allocation for T = m g: equal up to float64 rounding.
    assert np.allclose(theirs, ours, rtol=1e-12, atol=0)


@pytest.mark.parametrize(
    "case",
    [
        ("crazyflie", "rotorpy", "aero off"),
        ("hummingbird", "rotorpy", "aero off"),
        ("tarot-t18", "multirotor", "dxdt_speeds, DOP853 1e-12"),
    ],
)
def test_two_second_trajectories_agree(case):
    result, _, _ = agreement.run_case(*case)
    assert result.max_pitch < 1.3  # the run stays > 15 deg away from gimbal lock
    assert result.travel > 1.0  # and goes somewhere: the comparison is not trivial
    # Both sides integrate at rtol = atol = 1e-12 over ~10 m and ~200 tolerance-sized steps:
    # 1e-7 m and 1e-8 rad leave two orders of magnitude above the measured ~3e-9 / 5e-10.
    assert result.position < 1e-7
    assert result.attitude < 1e-8
    assert result.velocity < 1e-7
    assert result.rates < 1e-8


def test_drag_on_agrees_exactly():
    """With body and rotor drag on in both, rotoropt's exact |v| (issue #12) matches rotorpy."""
    model = _model("hummingbird", aero=True)
    x = agreement.INITIAL_STATE
    omega = agreement.rotor_pattern(model)
    sim = peers.rotorpy_vehicle(model.vehicle, aero=True)
    theirs = sim.statedot(peers.to_rotorpy_state(x, omega), {"cmd_motor_speeds": omega}, 0.01)
    accel, _ = _inertial_acceleration_up(model, x, omega)
    # Same formula, -|v| diag(c) v, evaluated in a different order: rounding only, ~1e-15
    # m/s^2 (the former 1 mm/s speed floor made this 1e-5 m/s^2).
    assert np.allclose(accel, theirs["vdot"], rtol=0, atol=1e-12)
    result, _, _ = agreement.run_case("hummingbird", "rotorpy", "drag matched")
    # The same bounds as with drag off (test_two_second_trajectories_agree).
    assert result.position < 1e-7
    assert result.attitude < 1e-8
    assert result.velocity < 1e-7
    assert result.rates < 1e-8


def test_multirotor_own_stepper_error_is_its_state_rounding():
    """multirotor's step_speeds rounds its state to 4 decimals each step; that is its error."""
    vehicle = peers.as_peers_model_it(rotoropt.load_vehicle("tarot-t18"))
    model = rotoropt.Model(vehicle, rotor_inertia=False)
    x0, omega = agreement.INITIAL_STATE, agreement.rotor_pattern(model)
    exact = agreement.rotoropt_trajectory(model, x0, omega)
    own = agreement.multirotor_trajectory(vehicle, x0, omega, own_stepper=True, dt=1e-3)
    rounded = agreement.rounded_rk4_trajectory(model, x0, omega, dt=1e-3)
    own_error = agreement.trajectory_difference(exact, own).position
    rounding_error = agreement.trajectory_difference(exact, rounded).position
    # Both are tenths of a metre (0.42 and 0.40 m measured); RK4 itself at 1 ms is ~1e-9 m.
    assert own_error > 0.05 and rounding_error > 0.05
    # The rounding alone reproduces multirotor's error to within a factor 1.5 (0.95 measured).
    assert 1 / 1.5 < own_error / rounding_error < 1.5
