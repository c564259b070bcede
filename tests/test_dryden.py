"""Dryden turbulence against MIL-F-8785C: spectra, variances, correlations, axes, sampling.

The oracles are the standard's formulas, written out here from the standard (not taken
from ``rotoropt.disturbances._dryden``): the one-sided spatial PSDs ``Phi(Omega)`` and
the correlation functions they transform to, ``rho_u = exp(-xi / L)`` and
``rho_v = exp(-xi / L) (1 - xi / (2 L))``.
"""

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.signal import welch

from rotoropt.disturbances import Turbulence
from rotoropt.disturbances._dryden import exact_step, shaping_filter, stationary_covariance

SIGMA = np.array([1.0, 2.0, 0.5])  # m/s, (u, v, w)
LENGTH = np.array([2.0, 2.0, 1.0])  # m
MEAN_WIND = 20.0 * np.array([math.cos(0.5), math.sin(0.5), 0.0])  # NED m/s, heading 0.5 rad
SPEED = 20.0  # m/s: L / V = 0.1 s (u, v) and 0.05 s (w)
DT = 0.01  # s: 0.1 and 0.2 of L / V, coarse, so that the discretisation matters
SAMPLES = 2**19  # 5243 s
SEGMENT = 512  # Welch segment: 2047 segments at 50 % overlap


def standard_psd(omega, sigma, length, axis):
    """MIL-F-8785C, one-sided over Omega >= 0 (rad/m), m^2/s^2 per rad/m."""
    x = length * omega
    if axis == 0:
        return sigma**2 * 2 * length / math.pi / (1 + x**2)
    return sigma**2 * length / math.pi * (1 + 3 * x**2) / (1 + x**2) ** 2


def per_hertz(f, sigma, length, axis):
    """One-sided temporal PSD per Hz, ``(2 pi / V) Phi(2 pi f / V)`` (what welch estimates)."""
    return 2 * math.pi / SPEED * standard_psd(2 * math.pi * np.abs(f) / SPEED, sigma, length, axis)


def sampled_psd(f, sigma, length, axis, dt):
    """PSD of the continuous process sampled every dt: the spectrum folded at 1 / dt.

    Sum over aliases f + k / dt; the terms fall as k^-2, so stopping at |k| = 4000 leaves
    < 1e-4 of the value at the Nyquist frequency.
    """
    k = np.arange(-4000, 4001)
    return per_hertz(f[:, None] + k / dt, sigma, length, axis).sum(axis=1)


@pytest.fixture(scope="module")
def series():
    turbulence = Turbulence(sigma=SIGMA, length_scale=LENGTH)
    t = np.arange(SAMPLES) * DT
    ned = turbulence.wind(t, np.random.default_rng(2026), MEAN_WIND)
    _, axes = turbulence.frame(MEAN_WIND)
    return turbulence, ned, ned @ axes  # the last: components along u, v, w


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_standard_psd_is_one_sided_with_variance_sigma_squared(axis):
    # The convention stated in _dryden: integral over Omega from 0 to inf is sigma^2.
    value, error = quad(standard_psd, 0, np.inf, args=(SIGMA[axis], LENGTH[axis], axis))
    assert value == pytest.approx(SIGMA[axis] ** 2, rel=1e-8)  # quad's error is ~1e-10


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_filters_have_the_standard_spectrum(axis):
    # |C (j omega I - A)^-1 B|^2 from white noise of unit one-sided PSD per rad/s equals
    # Phi(omega / V) / V: the filter's gain and form, without sampling.
    tau = LENGTH[axis] / SPEED
    a, b, c = shaping_filter(SIGMA[axis], tau, 1 if axis == 0 else 2)
    for omega in (0.0, 0.3 / tau, 1 / tau, 3 / tau, 30 / tau):
        h = c @ np.linalg.solve(1j * omega * np.eye(len(a)) - a, b)
        expected = standard_psd(omega / SPEED, SIGMA[axis], LENGTH[axis], axis) / SPEED
        assert abs(h[0, 0]) ** 2 == pytest.approx(expected, rel=1e-12)


def test_welch_spectrum_matches_the_standard(series):
    _, _, local = series
    f, estimate = welch(local, fs=1 / DT, nperseg=SEGMENT, axis=0)
    segments = (SAMPLES - SEGMENT) // (SEGMENT // 2) + 1
    # Welch (1967): with a Hann window at 50 % overlap neighbouring segments correlate by
    # 0.167 in amplitude, so each bin has relative standard error sqrt((1 + 2 0.167^2) / K)
    # = 2.3 % for K = 2047 segments. The bound is 4.5 of those (a correct generator passes
    # with probability > 1 - 1e-5 per bin). The window's leakage biases the estimate by
    # < 0.4 % at these bins (worked out from the standard's correlation functions).
    standard_error = math.sqrt((1 + 2 * 0.167**2) / segments)
    bins = np.array([4, 8, 16, 32, 64, 128, 240])  # omega L / V from 0.5 to 30 (u, v)
    for axis in range(3):
        oracle = sampled_psd(f[bins], SIGMA[axis], LENGTH[axis], axis, DT)
        ratio = estimate[bins, axis] / oracle
        print(f"axis {'uvw'[axis]}: estimate / standard = {np.round(ratio, 3)}")
        np.testing.assert_allclose(ratio, 1.0, atol=4.5 * standard_error)
    # The first-order form on v and w (before issue #12) is 2x the standard at low and 2/3 of
    # it at high frequency: at bins 4 and 128 it is off by 1.4-1.8x and 0.67x, far outside the
    # 4.5 standard errors (10 %) allowed above.
    for axis in (1, 2):
        f_test = f[[4, 128]]
        first_order = per_hertz(f_test, SIGMA[axis], LENGTH[axis], 0)
        off = first_order / per_hertz(f_test, SIGMA[axis], LENGTH[axis], axis)
        assert off[0] > 1 + 10 * standard_error and off[1] < 1 - 10 * standard_error


def test_sampling_folds_the_spectrum_at_the_nyquist_frequency(series):
    # Near the Nyquist frequency the sampled spectrum is about twice the continuous one
    # (the alias from above adds as much again): the samples are the continuous process,
    # not a discretisation that would follow the continuous PSD or fall below it.
    _, _, local = series
    f, estimate = welch(local[:, 1], fs=1 / DT, nperseg=SEGMENT)
    near_nyquist = f[[240]]
    folding = sampled_psd(near_nyquist, SIGMA[1], LENGTH[1], 1, DT) / per_hertz(
        near_nyquist, SIGMA[1], LENGTH[1], 1
    )
    assert folding[0] > 1.8
    measured = estimate[240] / per_hertz(near_nyquist, SIGMA[1], LENGTH[1], 1)[0]
    # 4.5 standard errors of the bin, as above.
    assert measured == pytest.approx(folding[0], rel=0.11)


def test_variances_are_sigma_squared(series):
    _, _, local = series
    total = SAMPLES * DT
    # Relative standard error of a sample std: sqrt(integral rho^2 dtau / (4 T)) with
    # integral rho^2 = L / V (u) and 5 L / (8 V) (v, w): 0.22 %, 0.17 %, 0.12 %; 1.5 %
    # is > 6 of them and still shows the 5 % excess of forward Euler at dt = 0.2 L / V.
    integral = LENGTH / SPEED * np.array([1.0, 5 / 8, 5 / 8])
    standard_error = np.sqrt(integral / (4 * total))
    assert np.all(6 * standard_error < 0.015)
    np.testing.assert_allclose(local.std(axis=0) / SIGMA, 1.0, atol=0.015)
    np.testing.assert_allclose(local.mean(axis=0) / SIGMA, 0.0, atol=0.015)


def test_correlation_functions_are_the_standards(series):
    _, _, local = series
    x = local - local.mean(axis=0)
    for axis in range(3):
        tau = LENGTH[axis] / SPEED
        for lags_in_tau in (0.5, 1.0, 2.0):
            lag = round(lags_in_tau * tau / DT)
            rho = np.mean(x[:-lag, axis] * x[lag:, axis]) / np.var(x[:, axis])
            xi = lag * DT / tau  # separation in length scales
            expected = math.exp(-xi) * (1.0 if axis == 0 else 1 - xi / 2)
            # Bartlett: the estimate's standard error is ~ sqrt(2 tau / T) = 0.6 % here;
            # 0.03 is 5 of them. rho_v crosses zero at 2 L; rho_u is still 0.135 there.
            assert abs(rho - expected) < 0.03, (axis, lags_in_tau, rho, expected)


def test_axes_follow_the_mean_wind(series):
    turbulence, ned, _ = series
    _, axes = turbulence.frame(MEAN_WIND)
    along = MEAN_WIND / np.linalg.norm(MEAN_WIND)
    np.testing.assert_allclose(axes[:, 0], along, atol=1e-15)  # u along the mean wind
    np.testing.assert_allclose(axes[:, 2], [0, 0, 1], atol=0)  # w down
    np.testing.assert_allclose(np.cross(axes[:, 0], axes[:, 1]), axes[:, 2], atol=1e-15)
    # NED covariance = axes diag(sigma^2) axes^T: the 2 m/s lateral sigma appears mostly
    # east-west for a wind towards heading 0.5 rad, and north-east are correlated.
    covariance = np.cov(ned.T)
    expected = axes @ np.diag(SIGMA**2) @ axes.T
    # Each entry mixes the sample variances of u, v and their covariance; their standard
    # errors (0.0044, 0.014, 0.007 (m/s)^2 over 52,000 L / V) give at most 0.0125 (m/s)^2 per
    # entry, and 0.05 is 4 of those. With N, E, D axes the north-east entry would be -1.26.
    np.testing.assert_allclose(covariance, expected, atol=0.05)


def test_heading_and_airspeed_override_the_mean_wind():
    turbulence = Turbulence(sigma=1.0, airspeed=8.0, heading=math.pi / 2)
    airspeed, axes = turbulence.frame((5.0, 0.0, 0.0))
    assert airspeed == 8.0
    np.testing.assert_allclose(axes, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)
    np.testing.assert_allclose(turbulence.correlation_time((5.0, 0.0, 0.0)), [25, 25, 6.25])
    # By default V is the mean wind speed, 3-D (an updraft also carries the air past).
    airspeed, _ = Turbulence(sigma=1.0).frame((3.0, 0.0, -4.0))
    assert airspeed == 5.0


@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize("dt_over_tau", [1e-4, 0.3, 7.0, 2000.0])
def test_exact_step_is_the_integral_of_the_noise(order, dt_over_tau):
    # Q(dt) = int_0^dt expm(A s) B pi B^T expm(A s)^T ds, by quadrature (an independent
    # route to P - Phi P Phi^T), and Phi(dt) = expm(A dt) in closed form for the cascade.
    tau = 0.2
    a, b, _ = shaping_filter(1.0, tau, order)
    p = stationary_covariance(a, b)
    dt = dt_over_tau * tau
    phi, q = exact_step(a, p, dt)
    decay = math.exp(-dt / tau)
    closed = decay * (np.eye(order) + (dt / tau) * np.eye(order, k=-1))
    np.testing.assert_allclose(phi, closed, rtol=1e-12, atol=1e-300)

    def entry(s, i, j):
        g = math.exp(-s / tau) * np.array([1.0, s / tau][:order]) / tau  # expm(A s) B
        return math.pi * g[i] * g[j]

    limit = min(dt, 60 * tau)  # beyond 60 tau the integrand is < exp(-120)
    integral = np.array(
        [
            [quad(entry, 0, limit, args=(i, j), epsabs=0, epsrel=1e-11)[0] for j in range(order)]
            for i in range(order)
        ]
    )
    # P - Phi P Phi^T cancels for a small step: its error is ~1e-16 |P|, relative to Q's
    # size ~ dt / tau |P| that is 1e-12 at dt = 1e-4 tau.
    np.testing.assert_allclose(q, integral, rtol=1e-9, atol=1e-15 * np.abs(p).max())


def test_uneven_steps_compose():
    # Two steps dt1, dt2 give the distribution of one step dt1 + dt2 (Chapman-Kolmogorov):
    # the uneven path is exact for any split of time.
    a, b, _ = shaping_filter(1.0, 0.1, 2)
    p = stationary_covariance(a, b)
    phi1, q1 = exact_step(a, p, 0.013)
    phi2, q2 = exact_step(a, p, 0.29)
    phi, q = exact_step(a, p, 0.303)
    np.testing.assert_allclose(phi2 @ phi1, phi, rtol=1e-13, atol=1e-16)
    np.testing.assert_allclose(phi2 @ q1 @ phi2.T + q2, q, rtol=1e-12, atol=1e-16)


def test_uniform_and_step_by_step_paths_agree():
    # The fast path (one lfilter per state) and the general loop of exact steps are two
    # routes to the same recursion on the same draws; they agree to rounding.
    turbulence = Turbulence(sigma=(1.0, 2.0, 0.5), length_scale=(2.0, 1.0, 0.5))
    t = np.arange(400) * 0.02
    uneven = t.copy()
    uneven[-1] += 1e-6  # breaks the uniform test, changes the last step only
    fast = turbulence.wind(t, np.random.default_rng(5), MEAN_WIND)
    loop = turbulence.wind(uneven, np.random.default_rng(5), MEAN_WIND)
    np.testing.assert_allclose(fast[:-1], loop[:-1], rtol=0, atol=1e-12)
    assert not np.allclose(fast[-1], loop[-1], rtol=0, atol=1e-15)  # the last step differs


def test_stationary_on_uneven_steps():
    # A long series on random steps of 0.001 to 3 L / V: the std stays sigma throughout.
    turbulence = Turbulence(sigma=(1.5, 1.0, 0.5), length_scale=(1.0, 1.0, 1.0), heading=0.0)
    tau = 1.0 / 5.0
    steps = np.random.default_rng(1).uniform(0.001, 3.0, 20_000) * tau
    t = np.concatenate([[0.0], np.cumsum(steps)])
    _, axes = turbulence.frame((5.0, 0, 0))
    local = turbulence.wind(t, np.random.default_rng(2), (5.0, 0, 0)) @ axes
    # Successive samples are 1.5 L / V apart on average (correlation < 0.3): the std's
    # relative standard error is < 1 / sqrt(N) = 0.7 %; 3 % is 4.2 of those.
    np.testing.assert_allclose(local.std(axis=0), turbulence.sigma, rtol=0.03)
    # The first sample is drawn from the stationary distribution: over 200 seeds (600
    # values, all sigma = 1.5) its std has relative standard error 2.9 %; 15 % is 5 of those.
    equal = Turbulence(sigma=1.5, length_scale=1.0, heading=0.0)
    first = np.array(
        [equal.wind(t[:1], np.random.default_rng(seed), (5.0, 0, 0))[0] for seed in range(200)]
    )
    assert first.std() == pytest.approx(1.5, rel=0.15)


def test_seeded_runs_are_reproducible():
    turbulence = Turbulence(sigma=(1.0, 1.0, 0.5), length_scale=(5.0, 5.0, 2.0))
    t = np.linspace(0.0, 20.0, 2001)
    first = turbulence.wind(t, np.random.default_rng(9), MEAN_WIND)
    np.testing.assert_array_equal(first, turbulence.wind(t, np.random.default_rng(9), MEAN_WIND))
    assert not np.allclose(first, turbulence.wind(t, np.random.default_rng(10), MEAN_WIND))


def test_time_must_not_run_backwards():
    with pytest.raises(ValueError, match="non-decreasing"):
        Turbulence(sigma=1.0).wind(np.array([0.0, 1.0, 0.5]), np.random.default_rng(0), (1, 0, 0))
