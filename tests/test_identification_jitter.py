"""The rotor speeds' variance inside a log interval: measured from a simulator's samples,
and fed to the model's terms quadratic in the speed (hand-checkable answers, no C)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import rotoropt as ro
from rotoropt.identification import FlightLog, read_csv, resample
from rotoropt.identification._shooting import _step, jitter_term, speed_profile
from rotoropt.model._integrators import RK4, explicit_rk_step

VEHICLE = "hummingbird"
DT = 0.01


@pytest.fixture(scope="module")
def model():
    return ro.Model(VEHICLE)


@pytest.fixture(scope="module")
def step(model):
    """The shooting step at the full parameter vector (SX, not compiled)."""
    q = ca.SX.sym("q", model.parameters.values.size)
    return _step(model, DT, False, q, q)


def _triangle(amplitude: float, rotors: int = 4):
    """Samples alternating 500 +- amplitude at 1 kHz over 1 s: their linear interpolant is
    a triangle wave, whose mean over each 10 ms interval (5 periods) is 500 and whose
    variance is amplitude^2 / 3."""
    t = np.arange(0.0, 1.0001, 0.001)
    speed = 500.0 + amplitude * (-1.0) ** np.arange(t.size)
    return t, np.column_stack([speed] * rotors)


def test_interval_variance_of_a_triangle_wave_is_a_third_of_its_amplitude_squared():
    t, speeds = _triangle(30.0)
    log = resample(rate=100.0, state_time=t, state=np.zeros((t.size, 12)), speed_time=t,
                   rotor_speed=speeds, speed_held=False)  # fmt: skip
    # 1e-9: rounding of the integrals of w^2 ~ 2.5e5 (rad/s)^2 over 1 s.
    np.testing.assert_allclose(log.rotor_speed[:-1], 500.0, rtol=1e-12)
    np.testing.assert_allclose(log.rotor_speed_variance[:-1], 300.0, rtol=1e-9)
    # The speeds at the new sample times: the samples themselves (the grid is on them;
    # 1e-12: the grid's times k / 100 against the samples' rounded k * 0.001).
    np.testing.assert_allclose(log.rotor_speed_instant, speeds[::10], rtol=1e-12)
    # Held telemetry carries only its means.
    held = resample(rate=100.0, state_time=t, state=np.zeros((t.size, 12)), speed_time=t,
                    rotor_speed=speeds)  # fmt: skip
    assert held.rotor_speed_variance is None and held.rotor_speed_instant is None


def test_speeds_with_dropouts_carry_their_means_alone():
    # A rotor whose speed was never logged, voltages given: the log is accepted as before
    # (the motor model drives the rotors) and carries no partial variance or instants.
    t, speeds = _triangle(30.0)
    speeds[:, 2] = np.nan
    log = resample(rate=100.0, state_time=t, state=np.zeros((t.size, 12)), speed_time=t,
                   rotor_speed=speeds, voltage_time=t, voltage=np.full((t.size, 4), 6.0),
                   speed_held=False)  # fmt: skip
    assert log.rotor_speed_variance is None and log.rotor_speed_instant is None
    assert np.all(np.isnan(log.rotor_speed[:, 2])) and np.all(np.isfinite(log.rotor_speed[:, 0]))


def test_rotoropt_csv_resampled_carries_the_variance(tmp_path):
    # rotoropt's CSV holds the simulator's speeds at instants (FlightResult.to_csv).
    t, speeds = _triangle(30.0)
    names = ["time", "x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r"]
    names += [f"Omega_{i + 1}" for i in range(4)]
    table = np.column_stack([t, np.zeros((t.size, 12)), speeds])
    path = tmp_path / "flight.csv"
    np.savetxt(path, table, delimiter=",", header=",".join(names), comments="", fmt="%.10g")
    log = read_csv(path, rate=100.0)
    np.testing.assert_allclose(log.rotor_speed_variance[:-1], 300.0, rtol=1e-9)


def test_jitter_term_is_half_the_second_derivative_times_the_variance(model):
    # Per rotor the thrust gains k_T var (1/2 * 2 k_T * var), so w_dot loses k_T var / m,
    # and the yaw moment -spin k_Q var, so r_dot gains -spin k_Q var / I_zz (diagonal
    # inertia); roll and pitch from CasADi's own second derivatives of the same model
    # (the route the four evaluations replace). Excesses of either sign in one call.
    n = model.n_rotors
    mean, excess = ca.SX.sym("m", n), ca.SX.sym("v", n)
    p = model.parameters.values
    term = ca.Function("term", [mean, excess], [jitter_term(model, mean, excess, p)])
    speeds, variance = np.array([450.0, 470.0, 430.0, 480.0]), np.array([100.0, -50.0, 400.0, 0])
    got = np.asarray(term(speeds, variance)).ravel()
    values = model.parameters.unpack(p)
    k_t, k_q = (np.asarray(v).ravel() for v in (values.k_thrust, values.k_torque))
    # 1e-9: the term is a difference of derivatives ~1e3 times larger, rounded.
    assert got[5] == pytest.approx(-np.sum(k_t * variance) / values.mass, rel=1e-9)
    yaw = -np.sum(np.array(model.spin) * k_q * variance) / float(np.asarray(values.inertia)[2, 2])
    assert got[11] == pytest.approx(yaw, rel=1e-9)
    omega = ca.SX.sym("w", n)
    xdot = model.dynamics_param(ca.DM.zeros(12), omega, ca.DM.zeros(3), p)
    hessians = [ca.Function("h", [omega], [ca.hessian(xdot[k], omega)[0]]) for k in range(12)]
    second = np.array([np.diag(np.asarray(h(speeds))) @ variance / 2 for h in hessians])
    np.testing.assert_allclose(got, second, rtol=1e-9, atol=1e-12)
    assert abs(got[9]) > 0.01 and abs(got[10]) > 0.01  # roll and pitch do see it here
    # Zero excess: exactly zero, so a log without variance steps as before.
    np.testing.assert_array_equal(np.asarray(term(speeds, np.zeros(n))).ravel(), 0.0)


def test_step_impulse_of_a_jittering_constant_speed_is_analytic(model, step):
    # A constant 500 rad/s with a triangle-wave jitter: the mean square is 500^2 + A^2 / 3
    # exactly, so one step from rest gains w by dt (g - k_T sum(mean square) / m) and the
    # jitter's share of it is -dt k_T 4 (A^2 / 3) / m, whatever else the step does.
    t, speeds = _triangle(30.0)
    log = resample(rate=100.0, state_time=t, state=np.zeros((t.size, 12)), speed_time=t,
                   rotor_speed=speeds, speed_held=False)  # fmt: skip
    jittering = speed_profile(log.time, log.rotor_speed, log.rotor_speed_variance)[10]
    smooth = speed_profile(log.time, log.rotor_speed)[10]
    np.testing.assert_allclose(jittering[:12], [500.0] * 4 + [0.0] * 8, atol=1e-6)
    p = model.parameters.values
    w = [float(np.asarray(step(np.zeros(15), u, p))[5, 0]) for u in (jittering, smooth)]
    values = model.parameters.unpack(p)
    k_t = float(np.sum(np.asarray(values.k_thrust)))
    # 1e-5: the body drag (2 c_D |w| ~ 1e-4 N s/m at w ~ 0.01 m/s) changes with the
    # jitter's own share of w, by 2e-6 of that share.
    assert w[0] - w[1] == pytest.approx(-DT * k_t * 300.0 / values.mass, rel=1e-5)
    # 1e-4: the same drag and the rotor's momentum torque at w, against the bare thrust.
    impulse = DT * (values.gravity - k_t * (500.0**2 + 300.0) / values.mass)
    assert w[0] == pytest.approx(impulse, rel=1e-4)


def test_step_mean_square_is_the_logged_one_whatever_the_profile(model, step):
    # speed_profile hands the step the logged variance less what its RK4 stages see of
    # the quadratic profile, so the thrust impulse over a step depends on the interval's
    # mean and mean square alone: a flat profile with variance V and a sloped, curved one
    # with the same logged V give the same change of w.
    n = model.n_rotors
    p = model.parameters.values
    time = np.arange(4) * DT
    mean = np.array([[400.0], [450.0], [560.0], [760.0]]) @ np.ones((1, n))
    variance = np.full_like(mean, 900.0)
    curved = speed_profile(time, mean, variance)[1]
    flat = np.concatenate([curved[:n], np.zeros(2 * n), np.full(n, 900.0)])
    assert np.all(np.abs(curved[n : 3 * n]) > 1.0)  # the profile does slope and curve
    assert np.all(curved[3 * n :] < 900.0)  # and its own variance is taken off
    w = [float(np.asarray(step(np.zeros(15), u, p))[5, 0]) for u in (curved, flat)]
    values = model.parameters.unpack(p)
    thrust = np.sum(np.asarray(values.k_thrust)) * (450.0**2 + 900.0)
    impulse = DT * (values.gravity - thrust / values.mass)
    # 1e-5: the two profiles differ in the rotor drag, linear in the speed and in w
    # (< 0.01 m/s here), by 1e-6 of the change; the profile's exact variance (dt^4 / 180
    # on the curvature) instead of what RK4's Simpson weights see (/ 72) misses by 4e-4.
    assert w[0] == pytest.approx(w[1], rel=1e-5)
    assert w[1] == pytest.approx(impulse, rel=1e-4)  # 1e-4: the same drag on the truth


def test_log_without_variance_steps_exactly_as_the_profile_alone(model, step):
    # The step before the variance was carried: RK4 through the speed profile only, on
    # symbolic parameters as the fixture's (numeric ones fold constants differently).
    n, p = model.n_rotors, model.parameters.values
    xa, u, q = ca.SX.sym("x", 16), ca.SX.sym("u", 3 * n), ca.SX.sym("q", p.size)
    s = (xa[15] - 0.5) * DT
    speed = u[:n] + s * u[n : 2 * n] + (s**2 - DT**2 / 12) * u[2 * n :]
    body = model._dynamics_accel_param(
        xa[:12], speed, u[n : 2 * n] + 2 * s * u[2 * n :], xa[12:15], q
    )
    f = ca.Function("f", [xa, u, q], [ca.vertcat(body, 0, 0, 0, 1 / DT)])
    rk = explicit_rk_step(f, DT, RK4)
    rng = np.random.default_rng(1)
    for _ in range(5):
        x = rng.normal(size=15) * 0.5
        profile = np.concatenate([rng.uniform(300, 700, n), rng.normal(size=2 * n) * 1e3])
        old = np.asarray(rk(np.append(x, 0.0), profile, p))[:15, 0]
        new = np.asarray(step(x, np.concatenate([profile, np.zeros(n)]), p))[:, 0]
        np.testing.assert_array_equal(new, old)


def test_profile_through_the_instants_keeps_the_mean_and_the_angular_momentum(model, step):
    # The quadratic with mean m through A and B: speed(-dt/2) = A, speed(dt/2) = B, and
    # its mean (Simpson's rule is exact on a quadratic) is m.
    n = model.n_rotors
    time = np.arange(3) * DT
    mean = np.array([[480.0, 470.0, 460.0, 450.0]] * 3)
    instant = np.array([[470.0, 480.0, 470.0, 480.0], [490.0, 460.0, 490.0, 460.0]] * 2)[:3]
    u = speed_profile(time, mean, None, instant)[0]
    slope, curvature = u[n : 2 * n], u[2 * n : 3 * n]
    for s, value in ((-DT / 2, instant[0]), (DT / 2, instant[1])):
        np.testing.assert_allclose(u[:n] + s * slope + (s**2 - DT**2 / 12) * curvature, value)
    # Angular momentum about b3: from rest, I_zz r + J sum(spin_i Omega_i) changes by the
    # yaw torque's impulse alone. Two profiles with the same means and the same logged
    # variance (so the same mean squares, hence torque impulses, in the step) but
    # different instants differ in r by -J sum(spin_i dOmega_i) / I_zz, dOmega_i the
    # difference of B_i - A_i between them.
    # Rotor drag off: it damps the yaw rate (hubs moving in their plane), 0.5 % of r here.
    p = model.parameters.values.copy()
    p[model.parameters.names.index("rotor_drag")] = 0.0
    equal = np.full((3, n), 470.0)
    ramps = np.array([[460.0, 480.0, 460.0, 480.0], [480.0, 460.0, 480.0, 460.0], [470.0] * 4])
    variance = np.full((3, n), 400.0)
    r = []
    for through in (ramps, equal):
        profile = speed_profile(time, equal, variance, through)[0]
        r.append(float(np.asarray(step(np.zeros(15), profile, p))[11, 0]))
    values = model.parameters.unpack(p)
    turned = np.array(model.spin) * (ramps[1] - ramps[0])
    inertia = float(np.asarray(values.inertia)[2, 2])
    expected = -float(np.sum(np.asarray(values.rotor_inertia).ravel() * turned)) / inertia
    assert abs(expected) > 1e-3  # rad/s: the reaction is what the instants change
    # 1e-6: the roll and pitch moments' timing within the step (equal impulses) couples
    # into r through omega x I omega at rates ~1e-3 rad/s.
    assert r[0] - r[1] == pytest.approx(expected, rel=1e-6)


def test_flight_log_refuses_a_bad_variance():
    t = np.arange(10) * 0.01
    with pytest.raises(ValueError, match="rotor_speed_variance has shape"):
        FlightLog(t, np.zeros((10, 12)), np.ones((10, 4)), rotor_speed_variance=np.ones((10, 3)))
    with pytest.raises(ValueError, match="must be finite and >= 0; sample 3"):
        variance = np.zeros((10, 4))
        variance[3, 1] = -1.0
        FlightLog(t, np.zeros((10, 12)), np.ones((10, 4)), rotor_speed_variance=variance)
    with pytest.raises(ValueError, match="rotor_speed_instant has shape"):
        FlightLog(t, np.zeros((10, 12)), np.ones((10, 4)), rotor_speed_instant=np.ones((9, 4)))
    with pytest.raises(ValueError, match="rotor_speed_instant must be finite; sample 2"):
        instant = np.ones((10, 4))
        instant[2, 0] = np.nan
        FlightLog(t, np.zeros((10, 12)), np.ones((10, 4)), rotor_speed_instant=instant)
