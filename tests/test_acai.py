"""Available control authority index (Du, Quan, Yang, Cai 2015) and rotor-failure analysis."""

import dataclasses
import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

import rotoropt
from rotoropt.analysis import acai, failure_analysis, thrust_allocation

DATA = Path(__file__).parent / "data"


def _paper_hexacopter(spins):
    """The paper's hexacopter: m_a = 1.535 kg, K = 6.125 N, r = 0.275 m, k_mu = 0.1, g = 9.8."""
    k_t, k_q = 1e-5, 1e-6  # k_q / k_t = k_mu = 0.1 m
    omega_max = math.sqrt(6.125 / k_t)
    k_e, resistance = 0.01, 0.1
    # Supply voltage at which the motor's steady speed against k_q Omega^2 is omega_max.
    v_max = (k_q * omega_max**2 + k_e**2 / resistance * omega_max) * resistance / k_e
    motor = rotoropt.vehicle.Motor(k_e=k_e, resistance=resistance, rotor_inertia=1e-5, v_max=v_max)
    propeller = rotoropt.vehicle.Propeller(k_thrust=k_t, k_torque=k_q)
    rotors = tuple(
        rotoropt.vehicle.Rotor(
            arm=0.275, angle=math.radians(60 * i), spin=s, propeller=propeller, motor=motor
        )
        for i, s in enumerate(spins)
    )
    inertia = ((0.0411, 0, 0), (0, 0.0478, 0), (0, 0, 0.0599))
    return rotoropt.Model(
        rotoropt.Vehicle(name="du2015", mass=1.535, inertia=inertia, rotors=rotors, gravity=9.8)
    )


PNPNPN = (1, -1, 1, -1, 1, -1)
PPNNPN = (1, 1, -1, -1, 1, -1)
_MODEL = _paper_hexacopter(PPNNPN)


def test_paper_healthy_value():
    model = _paper_hexacopter(PNPNPN)
    np.testing.assert_allclose(thrust_allocation(model)[1], 6.125, rtol=1e-12)
    # The paper gives 1.4861 for the healthy PNPNPN hexacopter (four decimals).
    assert acai(model) == pytest.approx(1.4861, abs=5e-5)


@pytest.mark.parametrize("model_factory", ["paper", "preset"])
def test_pnpnpn_loses_controllability_with_any_failure(model_factory):
    if model_factory == "paper":
        model = _paper_hexacopter(PNPNPN)
    else:
        model = rotoropt.Model(rotoropt.load_vehicle("hexacopter"))
    weight = model.vehicle.weight
    assert acai(model) > 0.01 * weight
    rows = failure_analysis(model)
    for row in rows:
        # The paper's headline: the hover wrench lies on the boundary (ACAI = 0 to rounding,
        # 1e-9 of the weight) -- hover is possible but not controllable.
        assert abs(row.acai) < 1e-9 * weight
        assert not row.controllable and row.can_hover
    # Hovering anyway needs the opposite rotor switched off (speed ~0 within IPOPT's push).
    hover = rows[0].rotor_speed
    assert hover is not None and hover[3] < 1e-2 * hover.max()


def test_ppnnpn_stays_controllable_after_four_of_six_failures():
    model = _paper_hexacopter(PPNNPN)
    rows = failure_analysis(model)
    controllable = [row.rotor for row in rows if row.controllable]
    # Four single failures leave a controllable hover, two (a cw/ccw pair) do not.
    assert controllable == [1, 2, 3, 4]
    assert all(row.acai < 0 and not row.can_hover for row in rows[4:])
    assert all(
        row.rotor_speed is not None and row.rotor_speed[row.rotor - 1] < 1 for row in rows[:4]
    )
    # The same holds for the preset built with these spins (tests/data).
    preset = rotoropt.load_vehicle(DATA / "hexacopter_ppnnpn.toml")
    assert [r.rotor for r in failure_analysis(preset) if r.controllable] == [1, 2, 3, 4]


@pytest.mark.parametrize("name", rotoropt.preset_names())
def test_healthy_presets_are_controllable(name):
    assert acai(rotoropt.load_vehicle(name)) > 0


def test_symmetric_failures_give_equal_acai():
    rows = failure_analysis(_paper_hexacopter(PPNNPN))
    # The mirror image of PPNNPN about the line between rotors 2-3 and 5-6 swaps the
    # rotors 1 <-> 4 and 2 <-> 3 (and all spins, which ACAI does not see): pairs agree.
    assert rows[0].acai == pytest.approx(rows[3].acai, rel=1e-12)
    assert rows[1].acai == pytest.approx(rows[2].acai, rel=1e-12)


def test_quadrotor_cannot_lose_a_rotor():
    rows = failure_analysis(rotoropt.load_vehicle("hummingbird"))
    assert all(row.acai < 0 and not row.can_hover and row.rotor_speed is None for row in rows)


def _attainable(b_f, upper, point):
    """LP oracle: is ``point`` = B_f f for some 0 <= f <= upper?"""
    n = b_f.shape[1]
    result = linprog(
        np.zeros(n), A_eq=b_f, b_eq=point, bounds=list(zip(np.zeros(n), upper, strict=True))
    )
    return result.status == 0


def test_acai_is_the_distance_to_the_boundary():
    model = rotoropt.Model(rotoropt.load_vehicle("hexacopter"))
    b_f, f_max = thrust_allocation(model)
    index = acai(model)
    hover = np.array([model.vehicle.weight, 0, 0, 0])
    rng = np.random.default_rng(0)
    directions = rng.normal(size=(40, 4))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    # Every point strictly inside the ball of radius ACAI is attainable...
    for d in directions:
        assert _attainable(b_f, f_max, hover + 0.999 * index * d)
    # ...and some point just outside it is not (along a facet normal).
    best = None
    for triple in itertools.combinations(range(6), 3):
        u = np.linalg.svd(b_f[:, triple])[0][:, 3]
        for normal in (u, -u):
            reach = 0.5 * np.sum(np.abs(normal @ b_f) * f_max) + normal @ (b_f @ f_max / 2 - hover)
            if best is None or reach < best[0]:
                best = (reach, normal)
    assert best[0] == pytest.approx(index, rel=1e-12)
    assert not _attainable(b_f, f_max, hover + 1.001 * index * best[1])


@settings(max_examples=25, deadline=None)
@given(
    rotor=st.integers(0, 5),
    levels=st.lists(st.floats(0.0, 1.0), min_size=2, max_size=2, unique=True),
)
def test_acai_falls_as_one_rotor_degrades(rotor, levels):
    model = _MODEL
    low, high = sorted(levels)
    eta_low, eta_high = np.ones(6), np.ones(6)
    eta_low[rotor], eta_high[rotor] = low, high
    # Shrinking one generator shrinks the zonotope: ACAI is monotone (rounding slack).
    assert acai(model, eta_low) <= acai(model, eta_high) + 1e-12


def test_bad_effectiveness():
    with pytest.raises(ValueError, match="effectiveness"):
        acai(_MODEL, [1.0, 1.0, 2.0, 1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="effectiveness = 1.5"):
        failure_analysis(_MODEL, effectiveness=1.5)


def test_degraded_rotor_analysis_and_rows_are_frozen():
    rows = failure_analysis(_MODEL, effectiveness=0.5)
    assert all(row.effectiveness == 0.5 and row.controllable for row in rows)
    with pytest.raises(dataclasses.FrozenInstanceError):
        rows[0].acai = 0.0
    assert set(rows[0].to_dict()) >= {"rotor", "acai", "controllable", "can_hover"}
