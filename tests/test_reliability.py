"""Outputs never half-written, results that own their arrays, one way to name a vehicle,
memoised Models and a cheap ``import rotoropt`` (issue #14)."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import exit_code
from hypothesis import given, settings
from hypothesis import strategies as st

import rotoropt
from rotoropt._util import codegen as _codegen
from rotoropt._util import output as _output
from rotoropt._util.checks import FULL_TURN, angle
from rotoropt.cli._types import positive
from rotoropt.model import _resolve as _resolve


@pytest.fixture
def no_compiler(monkeypatch, tmp_path):
    """The SX virtual machine: no compile time in the suite."""
    monkeypatch.setattr(_codegen, "compiler", lambda: None)
    monkeypatch.setenv("ROTOROPT_CACHE_DIR", str(tmp_path / "cache"))


# --------------------------------------------------------------- atomic writes
class Boom(RuntimeError):
    pass


@settings(max_examples=25, deadline=None)
@given(
    old=st.binary(max_size=64),
    new=st.binary(max_size=64),
    fail_at=st.integers(min_value=0, max_value=2),
)
def test_a_failed_write_keeps_every_destination_whole(tmp_path_factory, old, new, fail_at):
    # Two outputs written together; the writer of one fails part-way. Neither destination
    # may change (all or nothing) and no temporary file may be left in the folder.
    folder = tmp_path_factory.mktemp("out")
    first, second = folder / "a.csv", folder / "b.png"
    first.write_bytes(old)

    def writer(k):
        def write(tmp: Path) -> None:
            tmp.write_bytes(new[: len(new) // 2])
            if k == fail_at:
                raise Boom("disk full")
            tmp.write_bytes(new)

        return write

    items = [(first, writer(0)), (second, writer(1))]
    if fail_at < 2:
        with pytest.raises(Boom):
            _output.atomic_write_many(items)
        assert first.read_bytes() == old and not second.exists()
    else:
        _output.atomic_write_many(items)
        assert first.read_bytes() == new and second.read_bytes() == new
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        ["a.csv"] + ([] if fail_at < 2 else ["b.png"])
    )


def test_atomic_files_get_the_usual_mode_and_missing_folders(tmp_path):
    # mkstemp makes 0600 files; the finished file must have open()'s mode (0666 & ~umask).
    path = _output.atomic_write_text(tmp_path / "new" / "deeper" / "x.toml", "a = 1\n")
    mask = os.umask(0)
    os.umask(mask)
    assert path.read_text() == "a = 1\n"
    assert path.stat().st_mode & 0o777 == 0o666 & ~mask


def test_output_checks_name_the_problem(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(IsADirectoryError, match="is a folder"):
        _output.output_file(tmp_path)
    with pytest.raises(NotADirectoryError, match="is a file, not a folder"):
        _output.output_file(tmp_path / "f" / "g" / "x.csv")
    with pytest.raises(PermissionError, match="cannot create files"):
        _output.output_file("/proc/rotoropt-test.csv")  # not writable even by root
    with pytest.raises(NotADirectoryError, match="is a file"):
        _output.output_directory(tmp_path / "f")
    assert _output.output_file(tmp_path / "missing" / "x.csv") == tmp_path / "missing" / "x.csv"
    assert list(tmp_path.iterdir()) == [tmp_path / "f"]  # a check creates nothing


def test_a_staged_export_leaves_the_folder_as_it_was_on_failure(tmp_path):
    (tmp_path / "keep.txt").write_text("mine")

    def build(staging: Path):
        (staging / "a.c").write_text("int a;")
        raise Boom("codegen failed")

    with pytest.raises(Boom):
        _output.replace_into(tmp_path, build)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.txt"]


def test_study_short_settings_never_write_docs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert _output.study_folder(None, False, "x-short") == Path("x-short")
    assert _output.study_folder(None, True, "x-short") == Path("docs")
    assert _output.study_folder("docs", False, "x-short") == Path("docs")


@settings(max_examples=60, deadline=None)
@given(st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=6)))
def test_a_positive_option_accepts_exactly_the_positive_finite_numbers(value):
    import argparse

    text = value if isinstance(value, str) else repr(value)
    try:
        number = float(text)
    except ValueError:
        number = None
    if number is not None and math.isfinite(number) and number > 0:
        assert positive("duration")(text) == number
    else:
        with pytest.raises(argparse.ArgumentTypeError, match="duration|number"):
            positive("duration")(text)


@settings(max_examples=60, deadline=None)
@given(st.floats(allow_nan=False, allow_infinity=False, min_value=-1e6, max_value=1e6))
def test_angles_beyond_a_full_turn_are_refused(value):
    if abs(value) <= FULL_TURN:
        assert angle(value, "yaw") == value
    else:
        with pytest.raises(ValueError, match=r"yaw = .* full turn"):
            angle(value, "yaw")


# -------------------------------------------------------- CLI writes whole files
def test_tune_prints_the_gains_if_the_file_cannot_be_written_at_the_end(
    monkeypatch, tmp_path, capsys
):
    # The folder disappears (a full disk, a removed mount) while the tuning runs: the
    # gains must reach the user anyway, and the exit status says the file is missing.
    from rotoropt.pid import _gains_file as _gains
    from rotoropt.tuning import _tune as _tuning

    gains = rotoropt.default_gains("crazyflie")

    class Result:
        feasible, message, initial_cost, cost, wall_time = True, "ok", 1.0, 0.5, 0.1
        status, iterations = "Solve_Succeeded", 3  # the CLI prints ipopt's status
        margins, initial_margins = {}, {}
        input_margins, initial_input_margins, disk_margin, initial_disk_margin = {}, {}, 1.0, 1.0

        def __init__(self):
            self.gains = gains

        def save(self, path):
            raise PermissionError(13, "Permission denied", str(path))

    out = tmp_path / "gains.toml"
    monkeypatch.setattr(_tuning, "tune_pid", lambda *a, **k: Result())
    assert exit_code(["tune", "crazyflie", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "cannot write" in err and _gains.gains_toml(gains) in err
    assert not out.exists()


# ------------------------------------------------------------ results are values
def test_a_flight_result_owns_its_arrays(no_compiler):
    model = _resolve.as_model("crazyflie")
    omega_max = model.omega_max.copy()
    first = rotoropt.fly(model, rotoropt.references.hold((0, 0, -1)), duration=0.2)
    second = rotoropt.fly(model, rotoropt.references.hold((0, 0, -1)), duration=0.2)
    state = second.state.copy()
    first.omega_max[:] *= 0.5
    first.v_max[:] = 0.0
    first.state[:] = np.nan
    for group in first.internals.values():
        group[:] = -1.0
    first.internals["extra"] = np.zeros(1)
    np.testing.assert_array_equal(model.omega_max, omega_max)
    np.testing.assert_array_equal(second.omega_max, omega_max)
    np.testing.assert_array_equal(second.state, state)
    assert "extra" not in second.internals
    assert not any(np.any(g == -1.0) for g in second.internals.values())


# -------------------------------------------------------- one way to name a vehicle
def test_every_entry_point_takes_a_name_a_path_a_vehicle_or_a_model():
    path = Path(rotoropt.__file__).parent / "vehicle" / "presets" / "crazyflie.toml"
    vehicle = rotoropt.load_vehicle("crazyflie")
    model = rotoropt.Model("crazyflie")
    assert rotoropt.Model(path).vehicle == rotoropt.Model(vehicle).vehicle.replace(source=str(path))
    reference = rotoropt.trim(model).rotor_speed
    for name in ("crazyflie", vehicle, model):
        np.testing.assert_allclose(rotoropt.trim(name).rotor_speed, reference, rtol=1e-12)
        np.testing.assert_allclose(rotoropt.analysis.hover_rotor_speeds(name), reference, rtol=1e-9)
        assert rotoropt.analysis.acai(name) == pytest.approx(
            rotoropt.analysis.acai(model), rel=1e-12
        )
        assert rotoropt.default_gains(name) == rotoropt.default_gains(model)
    np.testing.assert_allclose(rotoropt.trim(path).rotor_speed, reference, rtol=1e-12)
    with pytest.raises(rotoropt.errors.VehicleError, match="vehicle = None"):
        rotoropt.trim(None)


def test_models_are_memoised_per_vehicle_with_a_bound(monkeypatch):
    monkeypatch.setattr(_resolve, "MODEL_CACHE_SIZE", 2)
    _resolve.clear_model_cache()
    base = rotoropt.load_vehicle("crazyflie")
    a = _resolve.as_model(base)
    assert _resolve.as_model(rotoropt.load_vehicle("crazyflie")) is a  # equal Vehicle
    assert _resolve.as_model("crazyflie") is a
    heavier = [base.replace(mass=base.mass * (1 + k / 100)) for k in (1, 2)]
    models = [_resolve.as_model(v) for v in heavier]
    assert models[0].vehicle.mass == pytest.approx(base.mass * 1.01)
    assert len(_resolve._MODELS) == 2 and (base, True) not in _resolve._MODELS  # oldest dropped
    assert _resolve.as_model(heavier[1]) is models[1]
    _resolve.clear_model_cache()


def test_memoised_models_keep_rotor_inertia_apart():
    """A Model without rotor inertia passes through as it is and never enters the cache, so
    the same Vehicle named again gets the default Model (rotor inertia on)."""
    _resolve.clear_model_cache()
    vehicle = rotoropt.load_vehicle("hummingbird")
    without = rotoropt.Model(vehicle, rotor_inertia=False)
    assert _resolve.as_model(without) is without
    default = _resolve.as_model(vehicle)
    assert default is not without and default.rotor_inertia
    assert _resolve.as_model("hummingbird") is default
    _resolve.clear_model_cache()


def test_importing_rotoropt_loads_no_numerics():
    # One subprocess (~0.1 s): the only way to see a fresh interpreter's modules.
    code = (
        "import sys, rotoropt, rotoropt.cli; rotoropt.cli.build_parser(); "
        "heavy = [m for m in ('casadi', 'scipy', 'control', 'matplotlib') if m in sys.modules]; "
        "print(heavy)"
    )
    env = {**os.environ, "PYTHONPATH": str(Path(rotoropt.__file__).parents[1])}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
    assert set(rotoropt.__all__) <= set(dir(rotoropt))
    assert rotoropt.fly.__module__ == "rotoropt.sim._fly"
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        rotoropt.nope  # noqa: B018


def test_former_top_level_names_warn_and_name_their_new_home():
    with pytest.warns(DeprecationWarning, match=r"use rotoropt\.references\.circle"):
        old = rotoropt.circle
    assert old is rotoropt.references.circle
    with pytest.warns(DeprecationWarning, match=r"rotoropt\.analysis\.FailureAuthority"):
        assert rotoropt.RotorFailure is rotoropt.analysis.FailureAuthority
    # The top level is the core workflow, about twenty names besides the subpackages.
    core = [n for n in rotoropt.__all__ if n not in rotoropt._SUBPACKAGES and n != "__version__"]
    assert 15 <= len(core) <= 25
    # Every error is a RotoroptError and keeps its ValueError / RuntimeError family.
    assert issubclass(rotoropt.errors.VehicleError, rotoropt.RotoroptError)
    assert issubclass(rotoropt.errors.VehicleError, ValueError)
    assert issubclass(rotoropt.errors.SimulationError, RuntimeError)
    assert issubclass(rotoropt.errors.SimulationError, rotoropt.RotoroptError)
