"""Monte-Carlo sweeps in this process: seeds, reproducibility, physics of the dispersion,
failures, the zarr store, bad input."""

import pickle

import numpy as np
import pytest

import rotoropt
from rotoropt.sim import Dispersion, SweepCase, _sweep, sweep, sweep_grid, sweep_summary
from rotoropt.sim._sweep_run import METRICS
from rotoropt.sim._sweep_spec import sample_draws

HOLD = rotoropt.references.hold((0.0, 0.0, -1.0))
STEP = rotoropt.references.step((0.5, 0.0, -1.0), start=(0.0, 0.0, -1.0))
WEATHER = rotoropt.Disturbances(
    turbulence=rotoropt.disturbances.Turbulence(0.5, airspeed=2.0, heading=0.0),
    noise=rotoropt.disturbances.SensorNoise(position=1e-3, attitude=1e-3),
)
DISPERSION = Dispersion(mass=0.1, inertia=0.15, k_thrust=0.05)


def _cases(controllers=("pid",), duration=0.5):
    return sweep_grid(
        vehicles="crazyflie",
        references={"step": STEP},
        durations=duration,
        controllers=controllers,
        disturbances={"light": WEATHER},
    )


@pytest.fixture(scope="module")
def reference_sweep():
    """PID and linear MPC, 4 samples, time series: the result the other tests re-fly."""
    cases = _cases(("pid", "lmpc"))
    return cases, sweep(cases, samples=4, dispersion=DISPERSION, series=True, seed=7)


def test_seeds_are_the_seed_sequence_tree():
    # SeedSequence(seed).spawn(n)[s].spawn(2): the documented tree, built directly.
    scales, seeds = sample_draws(3, [0, 5], DISPERSION)
    children = np.random.SeedSequence(3).spawn(6)
    for k, s in enumerate((0, 5)):
        plant, weather = children[s].spawn(2)
        u = np.random.default_rng(plant).uniform(-1.0, 1.0, 3)
        assert np.array_equal(scales[k], 1.0 + DISPERSION.half_widths * u)
        assert seeds[k] == weather.generate_state(1, np.uint64)[0]
    # Within the stated half-widths; no dispersion gives exactly the nominal plant.
    many, _ = sample_draws(0, range(200), DISPERSION)
    assert np.all(np.abs(many - 1.0) <= DISPERSION.half_widths)
    assert np.all(sample_draws(0, range(5), Dispersion())[0] == 1.0)


def test_subset_and_chunking_reproduce_bit_for_bit(reference_sweep):
    cases, full = reference_sweep
    part = sweep(cases, samples=[3, 1], dispersion=DISPERSION, series=True, seed=7, chunk=1)
    for name in (*METRICS, "status", "x", "theta"):
        assert np.array_equal(part[name].values, full[name].values[:, [3, 1]], equal_nan=True)
    assert np.array_equal(part["seed"].values, full["seed"].values[[3, 1]])
    # Another seed is another sweep.
    other = sweep(cases[:1], samples=1, dispersion=DISPERSION, seed=8)
    assert other["rmse"].values[0, 0] != full["rmse"].values[0, 0]


def test_result_layout(reference_sweep):
    cases, ds = reference_sweep
    assert ds["rmse"].dims == ("case", "sample") and ds["x"].dims == ("case", "sample", "time")
    assert list(ds["controller"].values) == ["pid", "lmpc"]
    assert set(ds["reference"].values) == {"step"} and set(ds["disturbance"].values) == {"light"}
    assert ds["mass_scale"].dims == ("sample",) and ds.attrs["seed"] == 7
    assert ds.attrs["retried_cases"] == [] and not ds["retried"].values.any()
    assert np.all(ds["status"].values == 0)
    # Time axis every output_dt; the series start at the hover point of the step.
    assert np.allclose(np.diff(ds["time"].values), 0.01)
    assert np.allclose(ds["x"].values[:, :, 0], 0.0) and np.allclose(ds["z"].values[:, :, 0], -1)
    # The stored error is the distance to the stored reference.
    error = np.hypot(ds["x"] - ds["ref_x"], np.hypot(ds["y"] - ds["ref_y"], ds["z"] - ds["ref_z"]))
    assert np.allclose(error.values, ds["position_error"].values)
    assert np.all(ds["rmse"].values <= ds["max_error"].values)


def test_a_sample_is_reflown_from_its_recorded_coordinates(reference_sweep):
    # Independent route: rotoropt.fly with the Mismatch and seed read back from the result.
    cases, ds = reference_sweep
    s = 2
    coords = ds.isel(sample=s)
    disturbances = cases[0].disturbances_for(
        np.array([coords[k].item() for k in ("mass_scale", "inertia_scale", "k_thrust_scale")]),
        int(coords["seed"].item()),
    )
    for c, controller in enumerate(("pid", rotoropt.LinearMpc(rotoropt.Model(cases[0].vehicle)))):
        flight = rotoropt.fly(
            "crazyflie", STEP, controller=controller, disturbances=disturbances, duration=0.5
        )
        rows = flight.state[::10, :3]
        swept = np.stack([ds[k].values[c, s] for k in ("x", "y", "z")], axis=1)
        # The PID in the batch and in fly are different Functions of the same closed loop
        # (with and without its log): equal to rounding; the MPC path is the same code.
        assert np.max(np.abs(swept - rows)) < (1e-9 if c == 0 else 0.0) + 1e-15
        assert ds["energy"].values[c, s] == pytest.approx(flight.energy[-1], rel=1e-9)


def test_heavier_plants_sink_lighter_ones_climb():
    # Mass dispersion alone, hovering: the PID's integrators are slow, so after 1 s the
    # height error has the sign of the mass error (NED: z grows downwards).
    with pytest.raises(ValueError, match="label"):
        sweep_grid(vehicles="crazyflie", references=[HOLD], durations=1.0)  # needs a label
    cases = sweep_grid(vehicles="crazyflie", references={"hold": HOLD}, durations=1.0)
    ds = sweep(cases, samples=8, dispersion=Dispersion(mass=0.1), series=True)
    sag = ds["z"].values[0, :, -1] - (-1.0)
    mass_error = ds["mass_scale"].values - 1.0
    assert np.all(np.sign(sag) == np.sign(mass_error))
    assert np.all(ds["inertia_scale"].values == 1.0)
    # The error grows with the mass error (monotone: the same loop, linear near hover).
    order = np.argsort(mass_error)
    assert np.all(np.diff(sag[order]) > 0)


def test_divergence_is_a_failure_not_an_error(tmp_path):
    # A quadrotor that loses a rotor cannot hold its attitude: that case fails in every
    # sample, and the healthy case in the same sweep is unaffected.
    failed = rotoropt.Disturbances(faults=(rotoropt.disturbances.RotorFault(0, at=0.05),))
    cases = sweep_grid(
        vehicles="crazyflie",
        references={"hold": HOLD},
        durations=3.0,
        disturbances={"calm": None, "rotor out": failed},
    )
    ds = sweep(cases, samples=2, store=tmp_path / "s.zarr", series=True)
    assert list(ds["status"].values[0]) == [0, 0] and list(ds["status"].values[1]) == [1, 1]
    assert np.all(np.isnan(ds["rmse"].values[1])) and np.all(ds["failure_time"].values[1] > 0.05)
    summary = sweep_summary(ds)
    assert summary[0]["failure_rate"] == 0.0 and summary[1]["failure_rate"] == 1.0
    assert summary[1]["rmse"] is None and summary[0]["settling_time"] is None
    # The zarr store holds what an in-memory sweep returns.
    memory = sweep(cases[:1], samples=2, series=True)
    assert np.array_equal(ds["rmse"].values[0], memory["rmse"].values[0])
    assert np.array_equal(ds["x"].values[0], memory["x"].values[0])
    assert ds.attrs["retried_cases"] == [] and list(ds["controller"].values) == ["pid"] * 2


def test_fly_batch_nan_keeps_the_other_flights():
    failed = rotoropt.Disturbances(faults=(rotoropt.disturbances.RotorFault(0, at=0.05),))
    args = {"duration": 3.0, "threads": 1}
    batch = rotoropt.fly_batch(
        "crazyflie", HOLD, disturbances=[None, failed], on_divergence="nan", **args
    )
    alone = rotoropt.fly_batch("crazyflie", HOLD, **args)
    assert np.array_equal(batch.state[0], alone.state[0])
    bad = np.isnan(batch.state[1]).any(axis=1)
    assert bad.any() and not bad[0] and np.all(bad[np.argmax(bad) :])
    with pytest.raises(rotoropt.errors.SimulationError, match="flight 1"):
        rotoropt.fly_batch("crazyflie", HOLD, disturbances=[None, failed], **args)


def test_lost_flights_count_as_failures(reference_sweep, capsys):
    cases, _ = reference_sweep
    ds = sweep(cases[:1], samples=2, lost_distance=1e-6, progress=True)
    assert np.all(ds["status"].values == 2) and np.all(np.isfinite(ds["rmse"].values))
    assert sweep_summary(ds)[0]["lost"] == 2
    assert "sweep" in capsys.readouterr().err  # the progress bar


def test_tasks_carry_no_casadi_objects(monkeypatch, reference_sweep):
    sent = []
    monkeypatch.setattr(_sweep, "run_tasks", lambda tasks, *a, **k: sent.extend(tasks))
    cases, _ = reference_sweep  # flown: the Models and compiled Functions exist
    unflown = sweep(cases, samples=3)
    assert np.all(unflown["status"].values == -1)  # nothing was flown
    payload = pickle.dumps(sent)
    assert sent and b"casadi" not in payload and len(payload) < 20_000 * len(sent)


def test_chunks_are_about_a_second():
    pid = _cases(duration=5.0)[0]
    # 5,000 steps a flight at 1e5 vehicle-steps/s per core: 20 flights a chunk.
    assert _sweep.chunk_size(pid, 1e-3) == 20
    assert _sweep.chunk_size(_cases(("nmpc",), duration=6.0)[0], 1e-3) == 1


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"samples": 0}, "samples"),
        ({"samples": [1, 1]}, "distinct"),
        ({"output_dt": 0.0105}, "multiple of dt"),
        ({"chunk": 0}, "chunk"),
        ({"seed": -1}, "seed"),
        ({"scheduler": 42}, "scheduler"),
        ({"dispersion": 0.1}, "Dispersion"),
    ],
)
def test_bad_input_is_refused_before_flying(kwargs, match):
    with pytest.raises(ValueError, match=match):
        sweep(_cases(), **kwargs)


def test_bad_descriptions():
    with pytest.raises(ValueError, match=r"Dispersion.mass = 1.5"):
        Dispersion(mass=1.5)
    with pytest.raises(ValueError, match="'mpc'"):
        SweepCase("crazyflie", HOLD, 1.0, controller="mpc")
    with pytest.raises(ValueError, match="duration"):
        SweepCase("crazyflie", HOLD, -1.0)
    late = rotoropt.Disturbances(faults=(rotoropt.disturbances.RotorFault(0, at=5.0),))
    with pytest.raises(ValueError, match=r"cases\[0\].*never happen"):
        sweep([SweepCase("crazyflie", HOLD, 1.0, disturbances=late)])
