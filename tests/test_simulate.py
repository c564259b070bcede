"""Open-loop simulation: results, gimbal lock and non-finite stops, argument checks."""

import math
from pathlib import Path

import numpy as np
import pytest

import rotoropt
from rotoropt.errors import GimbalLockError, SimulationError
from rotoropt.model._simulate import GIMBAL_MARGIN

DATA = Path(__file__).parent / "data"

DT = 1e-3  # s


@pytest.fixture(scope="module")
def quad(models):
    model = models("racer-5in")
    return model, rotoropt.analysis.hover_rotor_speeds(model)


def test_result_columns_and_time(quad):
    model, omega = quad
    result = rotoropt.simulate(model, np.zeros(12), omega, duration=0.2, dt=DT)
    assert result.time.shape == (201,) and result.time[-1] == pytest.approx(0.2, rel=1e-12)
    assert result.state.shape == (201, 12) and result.inputs.shape == (201, 4)
    with pytest.warns(DeprecationWarning, match=r"use \.state"):
        assert result.states is result.state  # the former name, for one release
    np.testing.assert_array_equal(result["theta"], result.state[:, 7])
    np.testing.assert_array_equal(result["Omega_3"], omega[2])
    with pytest.raises(KeyError, match="no column 'altitude'"):
        result["altitude"]
    # Hover stays hover (rounding of m g over 200 steps).
    assert np.max(np.abs(result.state)) < 1e-12


def test_inputs_as_a_function_of_time(quad):
    model, omega = quad
    # All rotors sqrt(1.1) faster after 0.1 s: thrust 1.1 m g, so w_dot = -0.1 g after the switch.
    boost = math.sqrt(1.1)
    result = rotoropt.simulate(
        model, np.zeros(12), lambda t: omega * (boost if t >= 0.1 - 1e-12 else 1.0),
        duration=0.3, dt=DT,
    )  # fmt: skip
    g = model.vehicle.gravity
    assert result["w"][-1] == pytest.approx(-0.1 * g * 0.2, rel=1e-9)  # RK4 exact (linear)


def test_pitching_through_gimbal_lock_stops_with_the_time(quad):
    model, omega = quad
    # Hover thrust and a 3 rad/s pitch rate with no moment: q stays 3 rad/s and
    # theta_dot = q cos(phi) = q, so theta = 3 t reaches the margin at t* below.
    q = 3.0
    x0 = np.zeros(12)
    x0[10] = q
    t_star = (math.pi / 2 - GIMBAL_MARGIN) / q
    with pytest.raises(SimulationError, match="gimbal lock") as info:
        rotoropt.simulate(model, x0, omega, duration=1.0, dt=DT)
    # The first stored sample at or past the margin: within one step after t*.
    assert t_star <= info.value.time < t_star + DT + 1e-12
    assert f"t = {info.value.time:.4g} s" in str(info.value)


def test_non_finite_state_stops_with_the_time(quad):
    model, omega = quad
    # An absurd rotor speed from t = 0.2 s overflows Omega^2 to inf.
    huge = np.full(4, 1e200)
    with pytest.raises(SimulationError, match="non-finite") as info:
        rotoropt.simulate(
            model, np.zeros(12), lambda t: huge if t >= 0.2 - 1e-12 else omega,
            duration=0.5, dt=DT,
        )  # fmt: skip
    # The input applied from t = 0.2 s makes the state at t = 0.2 s + dt non-finite.
    assert info.value.time == pytest.approx(0.2 + DT, abs=1e-9)


def test_initial_state_at_gimbal_lock_is_rejected(quad):
    model, omega = quad
    x0 = np.zeros(12)
    x0[7] = math.radians(89.9)
    with pytest.raises(GimbalLockError, match="89.900 deg"):
        rotoropt.simulate(model, x0, omega, duration=0.1)


@pytest.mark.parametrize("duration", [0.0, -1.0, math.inf, math.nan])
def test_bad_duration(quad, duration):
    model, omega = quad
    with pytest.raises(ValueError, match=f"duration = {duration!r}"):
        rotoropt.simulate(model, np.zeros(12), omega, duration=duration)


@pytest.mark.parametrize("dt", [0.0, -1e-3, math.nan])
def test_bad_dt(quad, dt):
    model, omega = quad
    with pytest.raises(ValueError, match=f"dt = {dt!r}"):
        rotoropt.simulate(model, np.zeros(12), omega, duration=0.1, dt=dt)


def test_bad_shapes(quad):
    model, omega = quad
    with pytest.raises(ValueError, match=r"x0 has shape \(11,\); expected \(12,\)"):
        rotoropt.simulate(model, np.zeros(11), omega, duration=0.1)
    with pytest.raises(ValueError, match=r"x0 has shape \(12,\); expected \(16,\)"):
        rotoropt.simulate(model, np.zeros(12), omega, duration=0.1, motors=True)
    with pytest.raises(ValueError, match="expected 4 .one per rotor"):
        rotoropt.simulate(model, np.zeros(12), omega[:3], duration=0.1)


def test_accepts_a_vehicle_and_clips_voltages(quad):
    model, _ = quad
    x0 = np.zeros(16)
    result = rotoropt.simulate(
        model.vehicle, x0, np.full(4, 2 * model.v_max[0]), duration=0.01, motors=True
    )
    np.testing.assert_array_equal(result.inputs, model.v_max[0])
    assert result.state_names[12:] == ("Omega_1", "Omega_2", "Omega_3", "Omega_4")


def test_failed_blade_element_solve_is_a_clear_simulation_error():
    """Descending at 20 m/s with the test rotor at 600 rad/s (v_h ~ 5.3 m/s) puts the inflow
    solve near the vortex-ring state where Newton has no reliable root: the run must stop with
    a SimulationError that says so, not a bare CasADi RuntimeError."""
    model = rotoropt.Model(rotoropt.load_vehicle(DATA / "bemt-quad.toml"))
    x0 = np.zeros(12)
    x0[5] = 20.0  # body w: descending at 20 m/s
    with pytest.raises(rotoropt.errors.SimulationError, match="vortex-ring"):
        rotoropt.simulate(model, x0, [600.0] * 4, duration=0.01)
