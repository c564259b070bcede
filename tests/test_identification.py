"""rotoropt.identification: the fit recovers known parameters, names what it cannot see,
and its files round-trip. Flights are short (4-6 s) and fits few-parameter, to stay cheap."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

import rotoropt as ro
from rotoropt.identification import (
    FlightLog,
    identify,
    log_from_flight,
    read_csv,
    read_log,
    resample,
)
from rotoropt.identification._excitation import excitation
from rotoropt.identification._unknowns import unknowns

VEHICLE = "hummingbird"
FIT = ("k_thrust", "inertia")


@pytest.fixture(scope="module")
def flight():
    """6 s of the shipped preset along a multisine excitation (no disturbances)."""
    reference = excitation(VEHICLE, duration=6.0, band=(0.5, 2.5), fade=1.0)
    return ro.fly(VEHICLE, reference, duration=6.0)


def _perturbed():
    """The preset with kT +5 % and the inertia diagonal -10 %: a wrong starting guess."""
    vehicle = ro.load_vehicle(VEHICLE)
    rotors = tuple(
        dataclasses.replace(
            r, propeller=dataclasses.replace(r.propeller, k_thrust=1.05 * r.propeller.k_thrust)
        )
        for r in vehicle.rotors
    )
    return vehicle.replace(inertia=tuple(tuple(0.9 * v for v in row) for row in vehicle.inertia),
                           rotors=rotors)  # fmt: skip


def test_noiseless_log_gives_back_the_true_values(flight):
    # From a 5-10 % wrong start the fit must land on the flown vehicle. The tolerance:
    # the 100 Hz model (RK4 on interval-mean rotor speeds) reproduces the 1 kHz flight to
    # ~1e-5 rad/s over a segment; the rotors' acceleration, taken from central differences
    # of interval means, is the largest error left and moves I_zz by 0.5 % (measured),
    # kT and I_xx, I_yy by < 0.3 %. A wrong model (a sign, a missing term) moves them by
    # the 5-10 % of the start or more.
    log = log_from_flight(flight, rate=100.0)
    result = identify(_perturbed(), log, fit=FIT)
    true = ro.load_vehicle(VEHICLE)
    expected = [true.rotors[0].propeller.k_thrust, *np.diag(true.inertia_matrix)]
    np.testing.assert_allclose(result.value, expected, rtol=1e-2)
    assert result.success and result.identifiability.rank == 4
    # The identified vehicle carries the fitted values and loads back from its file.
    assert result.vehicle.rotors[2].propeller.k_thrust == pytest.approx(result.value[0])
    assert np.diag(result.vehicle.inertia_matrix) == pytest.approx(result.value[1:])


def test_noisy_log_interval_covers_truth_and_matches_the_spread(flight):
    # White sensor noise on the logged states: the true values lie within 3 standard
    # errors (a fixed seed; 99.7 % per parameter if the errors are right), and the
    # segment-robust errors are never below the Gauss-Newton ones by more than the
    # scatter of a sandwich estimate from 24 segments (~1/sqrt(24) * 1.5 = 30 %).
    log = log_from_flight(flight, rate=100.0)
    noise = np.repeat([0.005, 0.01, 0.002, 0.005], 3)
    state = log.state + np.random.default_rng(5).normal(size=log.state.shape) * noise
    result = identify(VEHICLE, FlightLog(log.time, state, log.rotor_speed, None, "noisy"), FIT)
    true = ro.load_vehicle(VEHICLE)
    expected = np.array([true.rotors[0].propeller.k_thrust, *np.diag(true.inertia_matrix)])
    assert np.all(np.abs(result.value - expected) < 3 * result.std_error)
    assert np.all(result.std_error > 0.7 * result.gauss_newton_std_error)
    # Position, velocity and attitude residuals are their noise (8 %: 4 sigma of a
    # spread from 600 samples). The rates' are larger (documented in
    # docs/identification.md): the rotors' acceleration reaction from interval means.
    np.testing.assert_allclose(result.sigma[:9], noise[:9], rtol=0.08)


def test_scaling_every_force_and_inertia_together_is_named_unidentifiable(flight):
    # Without drag or momentum torque, multiplying mass, kT, kQ, the inertia and the rotor
    # inertia by one factor leaves F/m, M/I and the gyroscopic terms unchanged: that
    # direction is blind for any flight. The report must find rank m - 1 and name the
    # mass among the parameters it cannot separate (the fit itself is cut short: the
    # sensitivity matrix, not the estimate, is under test).
    base = ro.load_vehicle(VEHICLE)
    rotors = tuple(
        dataclasses.replace(r, propeller=dataclasses.replace(r.propeller, diameter=None))
        for r in base.rotors
    )
    plain = base.replace(rotors=rotors, aero=ro.vehicle.Aero())
    log = log_from_flight(flight, rate=100.0).window(0.0, 1.0)
    fit = ["mass", "k_thrust", "k_torque", "inertia", "rotor_inertia"]
    result = identify(plain, log, fit=fit, max_iter=2, compiled=False)
    report = result.identifiability
    assert report.rank == len(result.names) - 1
    assert len(report.unidentifiable) == 1 and "mass" in report.unidentifiable[0]
    assert not np.isfinite(result.std_error).all()


def test_unknown_names_and_groups():
    layout = ro.Model(VEHICLE).parameters
    ideal = (True,) * 4
    shared = unknowns(layout, "k_thrust,inertia", ideal_bldc=ideal)
    assert shared.names == ("k_thrust", "I_xx", "I_yy", "I_zz")
    p = shared.parameter_vector(shared.nominal)
    np.testing.assert_array_equal(p, layout.values)  # the nominal unknowns give p back
    each = unknowns(layout, ["k_thrust[:]", "k_e"], ideal_bldc=ideal)
    assert each.names[:4] == ("k_thrust[0]", "k_thrust[1]", "k_thrust[2]", "k_thrust[3]")
    assert "k_tau[0]" in each.entries[4]  # an ideal BLDC's torque constant follows k_e
    with pytest.raises(ValueError, match="did you mean 'k_thrust'"):
        unknowns(layout, ["k_thrst"], ideal_bldc=ideal)
    with pytest.raises(ValueError, match="rotors 0..3"):
        unknowns(layout, ["k_torque[4]"], ideal_bldc=ideal)
    with pytest.raises(ValueError, match="twice"):
        unknowns(layout, ["k_thrust", "k_thrust[1]"], ideal_bldc=ideal)


def test_resample_aligns_topics_exactly():
    # A linear state is interpolated exactly; the mean of a held signal over each new
    # interval is its exact average; topics at other times land on one grid.
    t_state = np.arange(0.0, 1.0001, 0.004)
    state = np.tile(t_state[:, None], (1, 12)) * np.arange(1, 13)
    t_volt = np.arange(0.0, 1.0001, 0.001)
    volt = np.tile((np.arange(t_volt.size) // 5 % 2)[:, None], (1, 4)).astype(float)  # 5 ms
    log = resample(rate=100.0, state_time=t_state, state=state, voltage_time=t_volt,
                   voltage=volt)  # fmt: skip
    np.testing.assert_allclose(log.state[:, 0], log.time, atol=1e-12)
    np.testing.assert_allclose(log.voltage[:-1], 0.5, atol=1e-9)  # half of each 10 ms is 1


def test_flight_log_refuses_bad_input():
    t = np.arange(10) * 0.01
    with pytest.raises(ValueError, match="neither rotor speeds nor motor voltages"):
        FlightLog(t, np.zeros((10, 12)))
    with pytest.raises(ValueError, match="not uniform"):
        FlightLog(np.r_[t[:5], t[5:] + 0.003], np.zeros((10, 12)), np.ones((10, 4)))
    with pytest.raises(ValueError, match=r"expected \(10, 12\)"):
        FlightLog(t, np.zeros((10, 11)), np.ones((10, 4)))


def test_csv_and_mapped_csv_read_the_same_log(flight, tmp_path):
    path = flight.to_csv(tmp_path / "flight.csv")
    own = read_csv(path, rate=100.0)
    reference = log_from_flight(flight, rate=100.0)
    np.testing.assert_allclose(own.state, reference.state, rtol=1e-8, atol=1e-9)
    # The same columns renamed, in degrees, rpm and milliseconds, through a mapping.
    columns = flight.columns()
    names = ["time", *ro.model.STATE_NAMES, *[f"Omega_{i}" for i in range(1, 5)]]
    scale = {"time": 1e3, "phi": 180 / math.pi, "theta": 180 / math.pi, "psi": 180 / math.pi}
    scale.update({f"Omega_{i}": 60 / (2 * math.pi) for i in range(1, 5)})
    data = np.column_stack([columns[n] * scale.get(n, 1.0) for n in names])
    np.savetxt(tmp_path / "other.csv", data, delimiter=",", comments="",
               header=",".join(f"col_{n}" for n in names))  # fmt: skip
    mapping = "\n".join(
        # rotoropt's speeds are the simulator's states at instants, as read_csv takes them.
        ['csv = "other.csv"', "rotors = 4", 'speeds = "instants"', "[columns]"]
        + [f'{n} = "col_{n}"' for n in names]
        + ["[units]", 'time = "ms"', 'attitude = "deg"', 'Omega = "rpm"']
    )
    (tmp_path / "other.toml").write_text(mapping)
    mapped = read_log(tmp_path / "other.toml", rate=100.0)
    np.testing.assert_allclose(mapped.state, own.state, rtol=1e-7, atol=1e-8)
    np.testing.assert_allclose(mapped.rotor_speed, own.rotor_speed, rtol=1e-7)


def test_excitation_stays_within_the_limits():
    reference = excitation(VEHICLE, duration=20.0, tilt_limit=math.radians(15))
    demand = ro.references.reference_demand(
        ro.Model(VEHICLE), reference, 20.0, tilt_limit=math.radians(15)
    )
    # Bisection to 2^-30 of the gain: the largest tilt sits at the limit from below.
    assert demand.feasible and demand.max_tilt > math.radians(14.9)
    start, end = reference.sample([0.0, 20.0]).as_array()
    np.testing.assert_allclose(start[3:9], 0, atol=1e-12)  # at rest at both ends
    np.testing.assert_allclose(end[3:9], 0, atol=1e-12)


def test_cli_identify_json_and_vehicle_file(flight, tmp_path, capsys):
    from rotoropt.cli import main

    csv = flight.to_csv(tmp_path / "flight.csv")
    out = tmp_path / "fitted.toml"
    code = main(["identify", VEHICLE, str(csv), "--fit", "k_thrust", "--rate", "100",
                 "--json", "--out", str(out)])  # fmt: skip
    assert code == 0
    report = json.loads(capsys.readouterr().out)
    assert set(report["parameters"]) == {"k_thrust"}
    fitted = ro.load_vehicle(out)
    assert fitted.rotors[0].propeller.k_thrust == pytest.approx(
        report["parameters"]["k_thrust"]["value"], rel=1e-12
    )


def test_cli_refuses_bad_input_before_work(tmp_path, capsys):
    from rotoropt.cli import main

    assert main(["identify", VEHICLE, str(tmp_path / "missing.csv")]) == 2
    assert "no such file" in capsys.readouterr().err
    csv = tmp_path / "x.csv"
    csv.write_text("time,x\n0,0\n")
    assert main(["identify", VEHICLE, str(csv), "--out", str(tmp_path / "f.txt")]) == 2
    assert "suffix" in capsys.readouterr().err


def test_one_continuous_trajectory_agrees_with_free_segments(flight):
    # continuity=True (one segment over the whole log, Bock's single-trajectory form) and
    # the default free segments fit the same noiseless half second to the same kT: the
    # data are one trajectory, so joining the segments changes nothing but the nodes
    # (1e-3: the interval-mean error of the default test, spread over fewer unknowns).
    log = log_from_flight(flight, rate=100.0).window(1.0, 1.5)
    joined = identify(VEHICLE, log, fit=["k_thrust"], continuity=True, compiled=False)
    free = identify(VEHICLE, log, fit=["k_thrust"], compiled=False)
    assert joined.segment_samples == log.time.size and free.segment_samples == 25
    np.testing.assert_allclose(joined.value, free.value, rtol=1e-3)
