"""The rotor speeds' variance inside a log interval: measured from a simulator's samples,
and fed to the model's terms quadratic in the speed (hand-checkable answers, no C)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import rotoropt as ro
from rotoropt.identification import FlightLog, resample
from rotoropt.identification._shooting import _jitter, _step

VEHICLE = "hummingbird"


@pytest.fixture(scope="module")
def model():
    return ro.Model(VEHICLE)


def test_interval_variance_of_a_triangle_wave_is_a_third_of_its_amplitude_squared():
    # Samples alternating 500 +- 30 at 1 kHz: their linear interpolant is a triangle wave,
    # whose mean over each 10 ms interval (5 periods) is 500 and variance 30^2 / 3.
    t = np.arange(0.0, 1.0001, 0.001)
    speed = 500.0 + 30.0 * (-1.0) ** np.arange(t.size)
    log = resample(rate=100.0, state_time=t, state=np.zeros((t.size, 12)), speed_time=t,
                   rotor_speed=np.column_stack([speed] * 4), speed_held=False)  # fmt: skip
    # 1e-9: rounding of the integrals of w^2 ~ 2.5e5 (rad/s)^2 over 1 s.
    np.testing.assert_allclose(log.rotor_speed[:-1], 500.0, rtol=1e-12)
    np.testing.assert_allclose(log.rotor_speed_variance[:-1], 300.0, rtol=1e-9)
    # Held telemetry carries only its means.
    held = resample(rate=100.0, state_time=t, state=np.zeros((t.size, 12)), speed_time=t,
                    rotor_speed=np.column_stack([speed] * 4))  # fmt: skip
    assert held.rotor_speed_variance is None


def test_jitter_term_is_half_the_second_derivative_times_the_variance(model):
    # At hover with zero velocity only thrust and torque see the speed's square: per rotor
    # the thrust gains k_T var (1/2 * 2 k_T * var), so w_dot loses k_T var / m, and the
    # yaw moment -spin k_Q var, so r_dot gains -spin k_Q var / I_zz (diagonal inertia).
    n = model.n_rotors
    x, mean, excess = ca.SX.sym("x", 12), ca.SX.sym("m", n), ca.SX.sym("v", n)
    p = ca.DM(model.parameters.values)
    body = model.dynamics_param(x, mean, ca.DM.zeros(3), p)
    term = ca.Function("term", [x, mean, excess], [_jitter(body, mean, excess)])
    values = model.parameters.unpack(model.parameters.values)
    variance = np.array([100.0, 0.0, 400.0, 0.0])
    got = np.asarray(term(np.zeros(12), np.full(n, 450.0), variance)).ravel()
    k_t, k_q = np.ravel(values.k_thrust), np.ravel(values.k_torque)
    assert got[5] == pytest.approx(-np.sum(k_t * variance) / values.mass, rel=1e-12)
    yaw = -np.sum(np.array(model.spin) * k_q * variance) / float(values.inertia[2, 2])
    assert got[11] == pytest.approx(yaw, rel=1e-12)
    # Rotor drag and the rotors' momentum are linear in the speed: no term in the
    # velocities' other axes nor in position or attitude.
    np.testing.assert_array_equal(got[[0, 1, 2, 3, 4, 6, 7, 8]], 0.0)


def test_step_mean_square_is_the_logged_one_whatever_the_profile(model):
    # speed_profile hands the step the logged variance less what its RK4 stages see of
    # the quadratic profile, so the thrust impulse over a step depends on the interval's
    # mean and mean square alone: a flat profile with variance V and a sloped, curved one
    # with the same logged V give the same change of w.
    from rotoropt.identification._shooting import speed_profile

    n, dt = model.n_rotors, 0.01
    q = ca.SX.sym("q", model.parameters.values.size)
    step = _step(model, dt, False, q, q)
    p = model.parameters.values
    time = np.arange(4) * dt
    mean = np.array([[400.0], [450.0], [560.0], [760.0]]) @ np.ones((1, n))
    variance = np.full_like(mean, 900.0)
    curved = speed_profile(time, mean, variance)[1]
    flat = np.concatenate([curved[:n], np.zeros(2 * n), np.full(n, 900.0)])
    assert np.all(np.abs(curved[n : 3 * n]) > 1.0)  # the profile does slope and curve
    x0 = np.zeros(15)
    w = [float(np.asarray(step(x0, u, p))[5, 0]) for u in (curved, flat)]
    values = model.parameters.unpack(p)
    thrust = np.sum(np.ravel(values.k_thrust)) * (450.0**2 + 900.0)
    impulse = dt * (values.gravity - thrust / values.mass)
    # 1e-5: the two profiles differ in the rotor drag, linear in the speed and in w
    # (< 0.01 m/s here), by 1e-6 of the change; the profile's exact variance (dt^4 / 180
    # on the curvature) instead of what RK4's Simpson weights see (/ 72) misses by 4e-4.
    assert w[0] == pytest.approx(w[1], rel=1e-5)
    assert w[1] == pytest.approx(impulse, rel=1e-4)  # 1e-4: the same drag on the truth


def test_flight_log_refuses_a_bad_variance():
    t = np.arange(10) * 0.01
    with pytest.raises(ValueError, match="rotor_speed_variance has shape"):
        FlightLog(t, np.zeros((10, 12)), np.ones((10, 4)), rotor_speed_variance=np.ones((10, 3)))
    with pytest.raises(ValueError, match="must be finite and >= 0; sample 3"):
        variance = np.zeros((10, 4))
        variance[3, 1] = -1.0
        FlightLog(t, np.zeros((10, 12)), np.ones((10, 4)), rotor_speed_variance=variance)
