"""Disturbances: gust shape, seeded turbulence, faults, mismatch, seeded noise.

The Dryden spectra, variances and axes are checked in ``tests/test_dryden.py``.
"""

import numpy as np
import pytest

import rotoropt
from rotoropt import Disturbances
from rotoropt.disturbances import Gust, Mismatch, RotorFault, SensorNoise, Turbulence


@pytest.fixture(scope="module")
def layout():
    return rotoropt.Model(rotoropt.load_vehicle("hexacopter")).parameters


def test_calm_default(layout):
    t = np.linspace(0.0, 1.0, 11)
    samples = Disturbances().sample(t, layout)
    np.testing.assert_array_equal(samples.wind, 0.0)
    np.testing.assert_array_equal(samples.parameters, np.tile(layout.values, (11, 1)))
    np.testing.assert_array_equal(samples.rotor_health, 1.0)
    np.testing.assert_array_equal(samples.noise, 0.0)
    assert samples.rotor_health.shape == (11, 6) and samples.noise.shape == (11, 12)


def test_gust_is_one_minus_cosine(layout):
    gust = Gust(amplitude=(2.0, -1.0, 0.5), start=1.0, duration=2.0)
    t = np.array([0.0, 0.999, 1.0, 1.5, 2.0, 2.5, 3.0, 3.001, 5.0])
    wind = Disturbances(wind=(1, 0, 0), gust=gust).sample(t, layout).wind
    shape = np.array([0, 0, 0, 0.5, 1.0, 0.5, 0, 0, 0])
    expected = np.array([1.0, 0, 0]) + np.outer(shape, [2.0, -1.0, 0.5])
    # cos(2 pi) and cos(pi / 2) are exact to rounding only.
    np.testing.assert_allclose(wind, expected, atol=1e-15)


def test_turbulence_is_seeded_and_independent_of_noise(layout):
    t = np.linspace(0.0, 10.0, 1001)
    turbulence = Turbulence(sigma=(1.0, 1.0, 0.5))
    mean = (3.0, 4.0, 0.0)
    first = Disturbances(wind=mean, turbulence=turbulence, seed=4).sample(t, layout)
    again = Disturbances(wind=mean, turbulence=turbulence, seed=4).sample(t, layout)
    other = Disturbances(wind=mean, turbulence=turbulence, seed=5).sample(t, layout)
    noisy = Disturbances(wind=mean, turbulence=turbulence, noise=SensorNoise(position=0.1), seed=4)
    np.testing.assert_array_equal(first.wind, again.wind)
    np.testing.assert_array_equal(first.wind, noisy.sample(t, layout).wind)
    assert not np.allclose(first.wind, other.wind)
    # The samples are the mean wind plus Turbulence.wind on the seed's first stream.
    stream = np.random.default_rng(np.random.SeedSequence(4).spawn(2)[0])
    np.testing.assert_array_equal(first.wind, np.asarray(mean) + turbulence.wind(t, stream, mean))


def test_turbulence_in_a_calm_mean_wind_needs_airspeed_and_heading():
    with pytest.raises(ValueError, match=r"Turbulence.airspeed and .heading.*\(0.0, 0.0, 0.0\)"):
        Disturbances(turbulence=Turbulence(sigma=1.0))
    with pytest.raises(ValueError, match=r"Turbulence.heading.*\(0.0, 0.0, -2.0\)"):
        Disturbances(wind=(0, 0, -2.0), turbulence=Turbulence(sigma=1.0))  # an updraft only
    calm = Disturbances(turbulence=Turbulence(sigma=1.0, airspeed=5.0, heading=0.3))
    assert calm.turbulence.frame(calm.wind)[0] == 5.0


def test_sensor_noise_seeded_and_scaled(layout):
    t = np.linspace(0.0, 100.0, 20001)
    noise = SensorNoise(position=0.01, velocity=0.1, attitude=0.002, rates=0.05)
    # The legacy global state is read only to show that sampling never touches it.
    state = np.random.get_state()  # noqa: NPY002
    samples = Disturbances(noise=noise, seed=1).sample(t, layout).noise
    # The global numpy random state is not touched.
    after = np.random.get_state()  # noqa: NPY002
    assert all(np.array_equal(a, b) for a, b in zip(state[1:], after[1:], strict=True))
    np.testing.assert_array_equal(
        samples, Disturbances(noise=noise, seed=1).sample(t, layout).noise
    )
    assert not np.allclose(samples, Disturbances(noise=noise, seed=2).sample(t, layout).noise)
    expected = np.repeat([0.01, 0.1, 0.002, 0.05], 3)
    # 20001 independent samples: relative standard error of a std 1 / sqrt(2 N) = 0.005.
    np.testing.assert_allclose(samples.std(axis=0), expected, rtol=0.03)


def test_mismatch_scales_mass_inertia_and_thrust(layout):
    mismatch = Mismatch(mass_scale=1.2, inertia_scale=0.8, k_thrust_scale=0.9)
    parameters = Disturbances(mismatch=mismatch).sample(np.array([0.0, 1.0]), layout).parameters
    expected = layout.values.copy()
    expected[layout.index("mass")] *= 1.2
    for name in ("I_xx", "I_yy", "I_zz", "I_xy", "I_xz", "I_yz"):
        expected[layout.index(name)] *= 0.8
    for i in range(layout.n_rotors):
        expected[layout.index(f"k_thrust[{i}]")] *= 0.9
    np.testing.assert_allclose(parameters, np.tile(expected, (2, 1)), rtol=1e-15)
    changed = np.flatnonzero(parameters[0] != layout.values)
    assert {layout.names[k] for k in changed} <= {"mass", "I_xx", "I_yy", "I_zz"} | {
        f"k_thrust[{i}]" for i in range(6)
    }


def test_rotor_fault_from_its_time(layout):
    faults = (
        RotorFault(rotor=2, at=1.0, effectiveness=0.0),
        RotorFault(4, at=0.5, effectiveness=0.5),
    )
    t = np.array([0.0, 0.5, 0.99, 1.0, 2.0])
    samples = Disturbances(faults=faults, mismatch=Mismatch(k_thrust_scale=0.9)).sample(t, layout)
    np.testing.assert_array_equal(samples.rotor_health[:, 2], [1, 1, 1, 0, 0])
    np.testing.assert_array_equal(samples.rotor_health[:, 4], [1, 0.5, 0.5, 0.5, 0.5])
    np.testing.assert_array_equal(samples.rotor_health[:, [0, 1, 3, 5]], 1.0)
    for name, nominal in (("k_thrust", 0.9), ("k_torque", 1.0)):
        column = samples.parameters[:, layout.index(f"{name}[2]")]
        base = layout.values[layout.index(f"{name}[2]")] * nominal
        np.testing.assert_allclose(column, base * np.array([1, 1, 1, 0, 0]), rtol=1e-15)
        column = samples.parameters[:, layout.index(f"{name}[4]")]
        base = layout.values[layout.index(f"{name}[4]")] * nominal
        np.testing.assert_allclose(column, base * np.array([1, 0.5, 0.5, 0.5, 0.5]), rtol=1e-15)


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: Turbulence(sigma=(-1.0, 0, 0)), "Turbulence.sigma"),
        (lambda: Turbulence(sigma=1.0, length_scale=(0, 1, 1)), "length_scale"),
        (lambda: Turbulence(sigma=1.0, airspeed=0.0), "airspeed"),
        (lambda: Turbulence(sigma=1.0, heading=float("nan")), "heading"),
        (lambda: Turbulence(sigma=(1, 2)), "sigma"),
        (lambda: RotorFault(0, effectiveness=1.5), "effectiveness.*1.5"),
        (lambda: RotorFault(0, effectiveness=-0.1), "effectiveness"),
        (lambda: RotorFault(-1), "rotor"),
        (lambda: RotorFault(1.5), "rotor"),
        (lambda: Gust((1, 0, 0), duration=0.0), "duration"),
        (lambda: Gust((1, 0)), "amplitude"),
        (lambda: Mismatch(mass_scale=0.0), "mass_scale"),
        (lambda: SensorNoise(position=-0.1), "position"),
        (lambda: Disturbances(wind=(1, 2)), "wind"),
        (lambda: Disturbances(seed=-1), "seed"),
        (lambda: Disturbances(gust=(1, 0, 0)), "gust"),
    ],
)
def test_bad_values_are_named(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_rotor_out_of_range_for_the_layout(layout):
    disturbances = Disturbances(faults=(RotorFault(6, at=1.0),))
    with pytest.raises(ValueError, match="rotor = 6 is out of range.*6 rotors"):
        disturbances.sample(np.array([0.0, 1.0]), layout)


def test_bad_time(layout):
    with pytest.raises(ValueError, match="non-decreasing"):
        Disturbances().sample(np.array([0.0, 1.0, 0.5]), layout)
    with pytest.raises(ValueError, match="finite"):
        Disturbances().sample(np.array([0.0, np.nan]), layout)
