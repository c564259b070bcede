"""The ``rotoropt fly`` command: JSON metrics, files, disturbances, gains, errors."""

import json
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import exit_code

from rotoropt._util import codegen as _codegen
from rotoropt.cli import main

DATA = Path(__file__).parent / "data"


@pytest.fixture(autouse=True)
def no_compiler(monkeypatch, tmp_path):
    """Run on the SX virtual machine (no compile time in the suite; the fallback path)."""
    monkeypatch.setattr(_codegen, "compiler", lambda: None)
    monkeypatch.setenv("ROTOROPT_CACHE_DIR", str(tmp_path / "cache"))


def _json(capsys, *argv):
    assert main(["fly", *argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_step_json_has_exactly_the_metrics(capsys):
    metrics = _json(
        capsys, "hummingbird", "--trajectory", "step", "--target", "1", "0", "-1", "--duration", "4"
    )
    assert list(metrics) == [
        "rmse",
        "max_error",
        "settling_time",
        "overshoot",
        "energy",
        "saturated_fraction",
    ]
    assert metrics["settling_time"] < 4 and metrics["overshoot"] < 0.1
    assert metrics["energy"] > 0


def test_circle_with_wind_gust_writes_plot_and_csv(capsys, tmp_path):
    plot, csv = tmp_path / "new" / "f.png", tmp_path / "new" / "f.csv"  # folder made on writing
    code = main(
        [
            "fly",
            "crazyflie",
            "--trajectory",
            "circle",
            "--radius",
            "0.5",
            "--period",
            "4",
            "--duration",
            "2",
            "--wind",
            "1",
            "0",
            "0",
            "--gust",
            "2",
            "--plot",
            str(plot),
            "--csv",
            str(csv),
        ]
    )
    out = capsys.readouterr().out
    assert code == 0 and "rmse" in out and f"figure written to {plot}" in out
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in plot.parent.iterdir()) == ["f.csv", "f.png"]  # no temporaries
    data = np.genfromtxt(csv, delimiter=",", names=True)
    assert data.shape == (2001,) and "ref_x" in data.dtype.names


@pytest.mark.parametrize("trajectory", ["hold", "figure8", "helix", "waypoints"])
def test_every_trajectory_flies(capsys, trajectory):
    metrics = _json(capsys, "hummingbird", "--trajectory", trajectory, "--duration", "1")
    assert np.isfinite(metrics["rmse"]) and metrics["settling_time"] is None


def test_failed_rotor_is_one_based(capsys):
    hex_file = str(DATA / "fly_hex_ppnnpn.toml")
    metrics = _json(
        capsys,
        hex_file,
        "--target",
        "0",
        "0",
        "-1",
        "--fail-rotor",
        "1",
        "--at",
        "0.5",
        "--duration",
        "3",
    )
    assert metrics["max_error"] < 0.1  # PPNNPN without rotor 1 still holds position
    assert exit_code(["fly", hex_file, "--fail-rotor", "0"]) == 2
    assert "rotor must be >= 1 (rotors are numbered from 1" in capsys.readouterr().err
    assert main(["fly", hex_file, "--fail-rotor", "7"]) == 2
    assert "1..6 (1-based)" in capsys.readouterr().err


def test_gains_file(capsys, tmp_path):
    gains = tmp_path / "g.toml"
    gains.write_text("[limits]\ntilt_deg = 10\n")
    slow = _json(
        capsys,
        "hummingbird",
        "--trajectory",
        "step",
        "--target",
        "3",
        "0",
        "0",
        "--duration",
        "3",
        "--gains",
        str(gains),
    )
    fast = _json(
        capsys, "hummingbird", "--trajectory", "step", "--target", "3", "0", "0", "--duration", "3"
    )
    assert slow["rmse"] > fast["rmse"]  # a 10 deg tilt limit accelerates more slowly
    gains.write_text("[limits]\ntilt = 10\n")
    assert main(["fly", "hummingbird", "--gains", str(gains)]) == 2
    assert "unknown key 'tilt'" in capsys.readouterr().err


def test_mpc_json_reports_the_solver_and_only_json(capsys):
    """With an MPC the JSON gains the solver's step counts (no wall-clock cap: nothing
    time-limited) and standard output holds that one JSON line, nothing from OSQP."""
    assert main(["fly", "crazyflie", "--controller", "nmpc", "--duration", "0.2", "--json"]) == 0
    out = capsys.readouterr().out
    assert out.count("\n") == 1
    solver = json.loads(out)["mpc"]
    assert solver == {
        "steps": 10,
        "failures": 0,
        "iteration_limited": 0,
        "time_limited": 0,
        "reinitialised": 0,
    }


def test_real_time_cap_is_opt_in_and_reported(capsys):
    # A step, where every QP has work to do: on the circle, with rotor inertia in the model,
    # OSQP's warm start already meets the tolerance at iteration 0 on 7 of the 10 steps
    # (status "solved", rightly not time-limited), so a cap cannot bite there.
    argv = ["fly", "crazyflie", "--controller", "lmpc", "--trajectory", "step"]
    argv += ["--duration", "0.2", "--real-time"]
    assert main([*argv, "1e-7", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["mpc"]["time_limited"] == 10
    assert main(["fly", "crazyflie", "--real-time", "0.002"]) == 2
    assert "--controller lmpc/nmpc" in capsys.readouterr().err
    assert main([*argv, "-1"]) == 2
    assert "--real-time -1.0" in capsys.readouterr().err
