"""The vehicle commands of the CLI: vehicles, show, simulate."""

from pathlib import Path

import numpy as np

import rotoropt
from rotoropt.analysis._figure_of_merit import figure_of_merit
from rotoropt.cli import main

DATA = Path(__file__).parent / "data"


def test_vehicles_lists_every_preset(capsys):
    assert main(["vehicles"]) == 0
    out = capsys.readouterr().out
    for name in rotoropt.preset_names():
        assert name in out
    assert "8 rotors" in out  # the Tarot T18


def test_show_prints_allocation_and_hover_speeds(capsys, models):
    assert main(["show", "crazyflie"]) == 0
    out = capsys.readouterr().out
    model = models("crazyflie")
    for row in model.allocation:
        assert "  ".join(f"{v:11.4e}" for v in row) in out
    for omega in rotoropt.analysis.hover_rotor_speeds(model):
        assert f"{omega:12.1f}" in out
    assert "mass          0.03 kg" in out and "kg m^2" in out


def test_simulate_writes_a_png(tmp_path, capsys):
    path = tmp_path / "s.png"
    status = main(["simulate", "hummingbird", "--duration", "0.5", "--plot", str(path)])
    assert status == 0
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    out = capsys.readouterr().out
    assert "after 0.5 s" in out and str(path) in out


def test_simulate_with_motors(capsys):
    assert main(["simulate", "crazyflie", "--duration", "0.1", "--motors"]) == 0
    assert "hover voltages" in capsys.readouterr().out


def test_show_a_vehicle_file(tmp_path, capsys):
    assert main(["show", str(DATA / "bemt-quad.toml")]) == 0
    out = capsys.readouterr().out
    assert "bemt" in out and np.isfinite(float(out.split("electrical power")[1].split()[0]))
    # The figure of merit printed is the model's (tests/test_propeller.py checks its value).
    merit = figure_of_merit(rotoropt.Model(rotoropt.load_vehicle(DATA / "bemt-quad.toml")))
    assert f"at hover: {merit[0]:.3f} on every rotor (without Prandtl tip loss)" in out


def test_show_says_a_quadratic_rotor_has_no_figure_of_merit(capsys):
    assert main(["show", str(DATA / "fly_uneven_quad.toml")]) == 0
    out = capsys.readouterr().out
    assert "figure of merit: n/a (no rotor diameter" in out
    assert "rotor inertia (gyroscopic moment, spin-up reaction) included" in out


def test_bad_vehicle_path_exits_2_with_a_message(tmp_path, capsys):
    missing = tmp_path / "missing.toml"
    assert main(["show", str(missing)]) == 2
    err = capsys.readouterr().err
    assert "rotoropt show: error:" in err and "no such vehicle file" in err
    assert main(["simulate", "no-such-preset"]) == 2
    assert "neither a vehicle file nor a preset" in capsys.readouterr().err
