"""Prioritised saturating allocation: exact inside the attainable set, roll/pitch > thrust > yaw
outside it, always inside the speed bounds, failed rotors excluded."""

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import rotoropt
from rotoropt.pid._mixer import prioritised_allocation

IDLE = 0.05


def _mixer(model):
    n = model.n_rotors
    wrench, health = ca.SX.sym("wrench", 4), ca.SX.sym("health", n)
    lower, upper = (IDLE * model.omega_max) ** 2, model.omega_max**2
    out = prioritised_allocation(ca.DM(model.allocation), wrench, health, lower, upper)
    f = ca.Function(
        "mix",
        [wrench, health],
        [out.squared, out.wrench, out.roll_pitch_scale, out.thrust, out.yaw_scale],
    )

    def call(w, h=None):
        h = np.ones(n) if h is None else h
        res = [np.asarray(v, dtype=float).ravel() for v in f(w, h)]
        return res[0], res[1], float(res[2][0]), float(res[3][0]), float(res[4][0])

    return call, lower, upper


@pytest.fixture(scope="module")
def mixers():
    cache = {}

    def get(models, name):
        if name not in cache:
            cache[name] = (models(name), *_mixer(models(name)))
        return cache[name]

    return get


@pytest.mark.parametrize("name", ["hummingbird", "hexacopter", "tarot-t18", "fly_uneven_quad"])
def test_feasible_wrench_is_met_exactly(models, mixers, name):
    model, mix, lower, upper = mixers(models, name)
    weight = model.vehicle.weight
    arm = float(np.mean(np.linalg.norm(model.rotor_positions, axis=1)))
    wanted = np.array([1.1 * weight, 0.02 * weight * arm, -0.03 * weight * arm, 0.0])
    wanted[3] = 0.1 * float(np.max(np.abs(model.allocation[3]))) * np.mean(upper)
    squared, wrench, s_rp, thrust, s_yaw = mix(wanted)
    # Regularisation 1e-9 of the normalised Gram matrix: relative error at that level.
    np.testing.assert_allclose(wrench, wanted, rtol=1e-6, atol=1e-9 * weight)
    assert s_rp == 1.0 and s_yaw == 1.0
    assert np.all(squared >= lower) and np.all(squared <= upper)
    # Same wrench as the bounded least-squares allocation of the foundation.
    reference = rotoropt.analysis.allocate(model, wanted, omega_min=np.sqrt(lower))
    np.testing.assert_allclose(wrench, reference.wrench, rtol=1e-6, atol=1e-9 * weight)


def test_too_much_yaw_gives_up_yaw_only(models, mixers):
    model, mix, lower, upper = mixers(models, "hummingbird")
    weight = model.vehicle.weight
    wanted = np.array([weight, 0.01, 0.0, 1.0])  # 1 N m of yaw is far out of reach
    squared, wrench, s_rp, thrust, s_yaw = mix(wanted)
    assert 0 < s_yaw < 1 and s_rp == 1.0
    # Thrust and roll/pitch kept to rounding; yaw as large as the bounds allow (a rotor at a bound).
    np.testing.assert_allclose(wrench[:3], wanted[:3], rtol=1e-6, atol=1e-9)
    assert 0 < wrench[3] < wanted[3]
    span = upper - lower
    at_bound = np.minimum(squared - lower, upper - squared) < 1e-9 * span
    assert at_bound.any()


def test_too_much_roll_keeps_direction_and_stays_in_bounds(models, mixers):
    model, mix, lower, upper = mixers(models, "hummingbird")
    weight = model.vehicle.weight
    wanted = np.array([weight, 3.0, -1.5, 0.0])  # far beyond the roll authority
    squared, wrench, s_rp, thrust, s_yaw = mix(wanted)
    assert 0 < s_rp < 1
    assert np.all(squared >= lower - 1e-9) and np.all(squared <= upper + 1e-9)
    # Roll/pitch direction kept: the delivered moment is s_rp times the wanted one.
    np.testing.assert_allclose(wrench[1:3], s_rp * wanted[1:3], rtol=1e-6, atol=1e-9)


def test_thrust_gives_way_to_roll_pitch(models, mixers):
    model, mix, lower, upper = mixers(models, "hummingbird")
    full = float(model.allocation[0] @ upper)
    wanted = np.array([full, 0.3, 0.0, 0.0])  # full thrust leaves no room to roll
    squared, wrench, s_rp, thrust, s_yaw = mix(wanted)
    assert s_rp == 1.0 and thrust < full
    np.testing.assert_allclose(wrench[1:3], wanted[1:3], rtol=1e-6, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(
    st.floats(-0.5, 3.0),
    st.floats(-2, 2),
    st.floats(-2, 2),
    st.floats(-2, 2),
    st.integers(-1, 5),
)
def test_always_in_bounds_and_finite(models, mixers, t, mx, my, mz, failed):
    model, mix, lower, upper = mixers(models, "hexacopter")
    weight = model.vehicle.weight
    health = np.ones(6)
    if failed >= 0:
        health[failed] = 0.0
    arm = 0.215
    squared, wrench, s_rp, thrust, s_yaw = mix(
        np.array([t * weight, mx * weight * arm, my * weight * arm, mz * 0.05]), health
    )
    assert np.all(np.isfinite(squared)) and np.all(np.isfinite(wrench))
    assert np.all(squared >= lower * (1 - 1e-12)) and np.all(squared <= upper * (1 + 1e-12))
    assert 0 <= s_rp <= 1 and 0 <= s_yaw <= 1


@pytest.mark.parametrize("failed", [0, 1, 2, 3])
def test_ppnnpn_hexacopter_hovers_without_a_rotor(models, mixers, failed):
    model, mix, lower, upper = mixers(models, "fly_hex_ppnnpn")
    health = np.ones(6)
    health[failed] = 0.0
    wanted = np.array([model.vehicle.weight, 0, 0, 0])
    squared, wrench, s_rp, thrust, s_yaw = mix(wanted, health)
    # The failed rotor's column is zero: the rest deliver the whole hover wrench.
    effective = model.allocation * health
    np.testing.assert_allclose(effective @ squared, wanted, rtol=1e-6, atol=1e-6)
    assert s_rp == 1.0 and s_yaw == 1.0


def test_pnpnpn_hexacopter_without_a_rotor_gives_up_yaw(models, mixers):
    model, mix, lower, upper = mixers(models, "hexacopter")
    health = np.ones(6)
    health[0] = 0.0
    wanted = np.array([model.vehicle.weight, 0, 0, 0])
    squared, wrench, s_rp, thrust, s_yaw = mix(wanted, health)
    np.testing.assert_allclose(wrench[:3], wanted[:3], rtol=1e-6, atol=1e-6)
    assert s_rp == 1.0
