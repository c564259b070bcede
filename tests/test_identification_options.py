"""rotoropt.identification: bounds, priors, drag and motor fits, and what the report names.

Every log is a short stretch of a noiseless flight of the shipped preset, so a fit that
recovers a value recovers it to the accuracy of the 100 Hz model (interval-mean rotor
speeds), and a parameter the flight cannot show must be named as such.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import rotoropt as ro
from rotoropt.identification import identify, log_from_flight
from rotoropt.identification._excitation import excitation

VEHICLE = "hummingbird"


@pytest.fixture(scope="module")
def vehicle():
    return ro.load_vehicle(VEHICLE)


@pytest.fixture(scope="module")
def excited():
    """3 s of the preset along a multisine excitation (no disturbances), at 100 Hz."""
    reference = excitation(VEHICLE, duration=4.0, band=(0.5, 2.5), fade=0.8)
    return log_from_flight(ro.fly(VEHICLE, reference, duration=4.0), rate=100.0).window(0.5, 3.5)


@pytest.fixture(scope="module")
def hover():
    """1 s of still hover: no rate, no moment, so the inertia leaves no trace in it."""
    flight = ro.fly(VEHICLE, ro.references.hold((0.0, 0.0, -2.0)), duration=1.0)
    return log_from_flight(flight, rate=100.0)


def test_an_active_bound_holds_the_value_and_is_reported(excited, vehicle):
    # The true kT lies above the upper bound: the fit must stop on the bound and say so
    # (its interval is then the bound's, not the data's).
    k_thrust = vehicle.rotors[0].propeller.k_thrust
    bounds = {"k_thrust": (0.5 * k_thrust, 0.98 * k_thrust)}
    start = _scaled_k_thrust(vehicle, 0.95)
    result = identify(start, excited, fit=("k_thrust",), bounds=bounds)
    assert result.value[0] == pytest.approx(0.98 * k_thrust, rel=1e-12)
    assert result.at_bound == ("k_thrust",)
    assert result.to_dict()["at_bound"] == ["k_thrust"]
    # An inactive bound is not reported: the same fit with room recovers kT (0.3 %: the
    # 100 Hz model's error, see test_identification.py) and names no bound.
    free = identify(start, excited, fit=("k_thrust",), bounds={"k_thrust": (0.0, 2 * k_thrust)})
    assert free.value[0] == pytest.approx(k_thrust, rel=3e-3)
    assert free.at_bound == ()


def _scaled_k_thrust(vehicle, factor):
    rotors = tuple(
        dataclasses.replace(
            r, propeller=dataclasses.replace(r.propeller, k_thrust=factor * r.propeller.k_thrust)
        )
        for r in vehicle.rotors
    )
    return vehicle.replace(rotors=rotors)


def test_a_prior_sets_what_the_data_cannot_see(hover, vehicle):
    # In still hover the moments are zero, so the inertia has no sensitivity at all. The
    # report must name the inertia, with infinite errors; with priors, each inertia
    # value is its prior's mean and its standard error the prior's (the data add
    # nothing), while kT, which hover does show, is recovered.
    k_thrust = vehicle.rotors[0].propeller.k_thrust
    bare = identify(vehicle, hover, fit=("k_thrust", "inertia"), max_iter=3)
    assert bare.identifiability.rank == 1
    blind = {name for group in bare.identifiability.unidentifiable for name in group}
    assert blind == {"I_xx", "I_yy", "I_zz"}
    assert np.all(np.isinf(bare.std_error[1:])) and np.isfinite(bare.std_error[0])
    inertia = np.diag(vehicle.inertia_matrix)
    mean = np.array([1.1, 0.9, 1.0]) * inertia
    std = np.array([0.2, 0.1, 0.3]) * inertia
    priors = {n: (m, s) for n, m, s in zip(("I_xx", "I_yy", "I_zz"), mean, std, strict=True)}
    result = identify(vehicle, hover, fit=("k_thrust", "inertia"), priors=priors)
    # 1e-6: the hover's rates are zero to rounding, so the data's pull is ~1e-12.
    np.testing.assert_allclose(result.value[1:], mean, rtol=1e-6)
    np.testing.assert_allclose(result.std_error[1:], std, rtol=1e-6)
    assert result.value[0] == pytest.approx(k_thrust, rel=1e-3)
    # The report is about the data: it still names the inertia the prior alone sets.
    assert result.identifiability.rank == 1
    assert {n for g in result.identifiability.unidentifiable for n in g} == blind


def test_rotor_drag_is_recovered(excited, vehicle):
    # rotor_drag is seen through the airspeed of every rotor, which the excitation
    # varies within each segment. Start 30 % off; 1 %: the model's 100 Hz error
    # (test_identification.py) is 0.3 % on kT, which rotor drag shares a force with.
    # The robust error of a noiseless fit measures the scatter of that model error,
    # not its bias, so the floor beside it is the model's 0.3 %: with the speeds'
    # variance and instants the log carries (rotoropt's own flight), the residuals
    # shrank 2-50 fold and the error to 0.02 %, while the fit is 0.21 % off (measured).
    true = vehicle.aero.rotor_drag
    start = vehicle.replace(aero=dataclasses.replace(vehicle.aero, rotor_drag=1.3 * true))
    result = identify(start, excited, fit=("rotor_drag",))
    assert result.value[0] == pytest.approx(true, rel=1e-2)
    assert abs(result.value[0] - true) < 3 * result.std_error[0] + 3e-3 * true


def _scaled_motor(vehicle, **factors):
    rotors = tuple(
        dataclasses.replace(
            r,
            motor=dataclasses.replace(
                r.motor, **{k: f * getattr(r.motor, k) for k, f in factors.items()}
            ),
        )
        for r in vehicle.rotors
    )
    return vehicle.replace(rotors=rotors)


def test_motor_constants_and_rotor_inertia_are_recovered(excited, vehicle):
    # Driven by the logged voltages, the rotor speeds become states: J dOmega/dt =
    # k_e (v - k_e Omega) / R - Q(Omega) shows k_e / R, k_e^2 / R and, through the
    # known Q, the rotor inertia J. From 10-20 % off, within 10 %: the voltages are
    # interval means of the 1 kHz commands, and the speed loop's answer inside each
    # 10 ms interval is what a 100 Hz log cannot hold (docs/identification.md). Measured
    # on this log: k_e +0.8 %, R -5.9 %, J -4.0 %; a wrong motor law (a sign, a missing
    # term) stays near the start or beyond it.
    motor = vehicle.rotors[0].motor
    start = _scaled_motor(vehicle, k_e=1.1, resistance=0.85, rotor_inertia=1.2)
    fit = ("k_e", "resistance", "rotor_inertia")
    # compiled=False: the motors' step Jacobian is ~5.6 MB of C, 1-2 min of gcc on an
    # empty cache (CI), against ~15 s for the whole fit on CasADi's VM; the compiled route
    # is tested by the other identification tests.
    result = identify(start, excited, fit=fit, motors=True, compiled=False)
    true = [motor.k_e, motor.resistance, motor.rotor_inertia]
    np.testing.assert_allclose(result.value, true, rtol=0.1)
    assert result.identifiability.rank == 3


def test_the_report_names_motor_constants_the_data_cannot_separate(excited, vehicle):
    # With k_tau = k_e (an ideal BLDC), the motor shows only k_e / R and k_e^2 / R + k_df:
    # two numbers for three constants, a blind direction for any flight. The report must
    # find rank 2 and name it (the fit is cut short: the report is under test).
    fit = ("k_e", "resistance", "k_df")
    # compiled=False for the reason given in the test above.
    result = identify(vehicle, excited, fit=fit, motors=True, max_iter=2, compiled=False)
    report = result.identifiability
    assert report.rank == 2
    assert len(report.unidentifiable) == 1
    # In relative units the blind direction is almost all k_df: its starting value is 0,
    # so its unit is a small default, and a change of k_e and R along the direction is
    # matched by a large change of k_df in that unit.
    assert "k_df" in report.unidentifiable[0]
    assert not np.isfinite(result.std_error).all()
