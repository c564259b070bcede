"""Implausible vehicles and gains get a warning naming the value and its range; the
presets get none; impossible gains stay errors (issue #14, point 3)."""

from __future__ import annotations

import tomllib
import warnings
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import rotoropt
from rotoropt.cli import main
from rotoropt.vehicle._file import vehicle_from_dict
from rotoropt.vehicle._plausibility import RANGES, allocation_condition, vehicle_warnings

DATA = Path(__file__).parent / "data"
BASE = tomllib.loads((DATA / "asymmetric.toml").read_text())  # a plausible 1.2 kg quad


def _vehicle(**changes):
    data = {**BASE, "motor": dict(BASE["motor"]), "rotors": [dict(r) for r in BASE["rotors"]]}
    for key, value in changes.items():
        table, _, name = key.rpartition(".")
        if table == "rotors":
            for rotor in data["rotors"]:
                rotor[name] = value
        elif table:
            data[table][name] = value
        else:
            data[name] = value
    return vehicle_from_dict(data, source="test.toml")


def test_presets_and_test_vehicles_are_plausible():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for source in [*rotoropt.preset_names(), *sorted(DATA.glob("*.toml"))]:
            vehicle = rotoropt.load_vehicle(source)
            assert vehicle_warnings(vehicle) == (), source


@pytest.mark.parametrize(
    ("changes", "fragment"),
    [
        # the examples: each loaded without a word before
        ({"inertia": [1000.0, 1000.0, 1000.0]}, "inertia: principal moment / (mass"),
        ({"rotors.arm": 1000.0}, "rotors[0].arm: arm length 1000 m"),
        ({"motor.v_max": 1e6}, "supply voltage 1e+06 V is outside the plausible range [1, 120]"),
        ({"motor.rotor_inertia": 0.03}, "n * rotor_inertia / largest principal moment 5.455"),
        # unit slips
        ({"mass": 1200.0}, "total mass 1200 kg"),
        ({"motor.k_e": 1.0}, "motor velocity constant 60 / (2 pi k_e) 9.549 rpm/V"),
        ({"motor.resistance": 120.0}, "winding resistance 120 ohm"),
    ],
)
def test_implausible_values_warn_with_the_value_and_the_range(changes, fragment):
    vehicle = _vehicle(**changes)  # still loads: possible, merely implausible
    found = vehicle_warnings(vehicle)
    assert any(fragment in message for message in found), found
    assert all("docs/vehicle-files.md" in message for message in found)
    assert sum("more rotors" in m for m in found) <= 1  # one message per quantity


def test_load_vehicle_warns_and_show_prints_the_warnings(tmp_path, capsys):
    text = (DATA / "asymmetric.toml").read_text().replace("v_max = 16.8", "v_max = 1e6")
    path = tmp_path / "volts.toml"
    path.write_text(text)
    with pytest.warns(rotoropt.errors.ImplausibleVehicleWarning, match="supply voltage 1e"):
        rotoropt.load_vehicle(path)
    assert main(["show", str(path)]) == 0
    out = capsys.readouterr()
    assert "plausibility: 1 warning" in out.out
    assert "warning: rotors[0].motor: supply voltage 1e+06 V" in out.out
    assert "(and 3 more rotors)" in out.out
    assert "warning" not in out.err  # listed once, in the description


def test_a_near_singular_allocation_is_reported_with_its_condition_number():
    # Rotors bunched towards the nose: roll and pitch authority differ by a large factor.
    angles = [10.0, 20.0, 340.0, 350.0]
    rotors = [{**r, "angle": a} for r, a in zip(BASE["rotors"], angles, strict=True)]
    vehicle = vehicle_from_dict({**BASE, "rotors": rotors}, source="bunched.toml")
    condition = allocation_condition(vehicle)
    assert condition > RANGES["allocation_condition"][1]
    assert any(f"{condition:.4g}" in m for m in vehicle_warnings(vehicle))
    assert allocation_condition(rotoropt.load_vehicle("hummingbird")) == pytest.approx(1.0)


@settings(max_examples=30, deadline=None)
@given(scale=st.floats(min_value=1e-3, max_value=1e3))
def test_scaling_the_mass_warns_exactly_outside_the_mass_range(scale):
    # Inertias (airframe and rotors) scale with the mass, so only the mass can leave its range.
    mass = BASE["mass"] * scale
    inertia = [i * scale for i in BASE["inertia"]]
    rotor_inertia = BASE["motor"]["rotor_inertia"] * scale
    found = vehicle_warnings(
        _vehicle(mass=mass, inertia=inertia, **{"motor.rotor_inertia": rotor_inertia})
    )
    low, high = RANGES["mass"][:2]
    assert any("total mass" in m for m in found) == (not low <= mass <= high)
    assert all("total mass" in m for m in found)


def test_impossible_gains_are_errors_and_implausible_ones_warn(tmp_path):
    base = rotoropt.default_gains("crazyflie")
    with pytest.raises(rotoropt.errors.GainsError, match="idle = 1.0: .* must be < 1"):
        base.with_values(idle=1.0)
    with pytest.raises(rotoropt.errors.GainsError, match="max_tilt = 95 deg: must be < 90 deg"):
        base.with_values(max_tilt=0.5277777777777778 * 3.141592653589793)
    path = tmp_path / "gains.toml"
    path.write_text("[motor]\nidle = 0.7\n[limits]\ntilt_deg = 85\n")
    with pytest.warns(rotoropt.errors.ImplausibleGainsWarning) as record:
        gains = rotoropt.pid.load_gains(path, base=base)
    messages = [str(w.message) for w in record]
    assert any("idle = 0.7 - is outside the plausible range [0, 0.5]" in m for m in messages)
    assert any("max_tilt = 85 deg is outside" in m for m in messages)
    assert gains["idle"] == 0.7  # loaded as given: implausible, not impossible
