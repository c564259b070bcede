"""C export: the generated code, compiled with gcc and run, equals the Python evaluation.

Each kind is exported and compiled once per vehicle (a quadrotor and the hexacopter);
the compiled ``main.c`` reads inputs from a file and prints every output with %.17g.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess

import casadi as ca
import numpy as np
import pytest
from cli_helpers import exit_code

import rotoropt
from rotoropt import cli
from rotoropt.cli._export import _KINDS
from rotoropt.errors import ExportError
from rotoropt.export._c_code import EXPORT_KINDS, export_c
from rotoropt.pid._gains import default_gains
from rotoropt.pid._gains_file import load_gains, save_gains
from rotoropt.sim._closed_loop import ClosedLoop
from rotoropt.sim._setup import initial_controller_state, initial_state

VEHICLES = ("crazyflie", "hexacopter")
CASES = [(v, k) for v in VEHICLES for k in EXPORT_KINDS]
# The C code runs the same operations in the same order as CasADi's virtual machine
# (x86-64 gcc -O2 emits no fused multiply-adds, same libm), so agreement is to rounding;
# 1e-12 is the bound. The floor of 1 (in the output's unit) covers entries that
# are zero up to the rounding of O(1) terms (g - T/m at hover).
RTOL, FLOOR = 1e-12, 1.0
ALLOWED_HEADERS = {"math.h", "stdio.h", "stdlib.h", "string.h"}
GCC = shutil.which("gcc")


def _clean_env():
    """The environment without any extra include or library path (so no CasADi headers)."""
    env = dict(os.environ)
    for key in ("CPATH", "C_INCLUDE_PATH", "CPLUS_INCLUDE_PATH", "LIBRARY_PATH"):
        env.pop(key, None)
    return env


def _compile_command(result):
    stem = result.files[0].name
    return [GCC, "-O2", "-std=c99", "-o", "example", "main.c", stem, "-lm"]


@pytest.fixture(scope="module")
def exports(tmp_path_factory):
    """``(vehicle, kind) -> ExportResult``, each compiled to ``example`` in its directory."""
    assert GCC is not None, "the C export tests need gcc on the PATH"
    root = tmp_path_factory.mktemp("export")
    results, jobs = {}, []
    for vehicle, kind in CASES:
        result = export_c(vehicle, kind, root / f"{vehicle}-{kind}", motors=True)
        results[vehicle, kind] = result
        process = subprocess.Popen(
            _compile_command(result),
            cwd=result.directory,
            env=_clean_env(),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        jobs.append((result, process))
    for result, process in jobs:
        _, err = process.communicate()
        assert process.returncode == 0, f"gcc failed in {result.directory}:\n{err[-3000:]}"
    return results


def _run(result, *args):
    done = subprocess.run(
        ["./example", *args], cwd=result.directory, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    values: dict[tuple[str, str], list[float]] = {}
    for line in done.stdout.splitlines():
        function, output, index, value = line.split()
        column = values.setdefault((function, output), [])
        assert int(index) == len(column)
        column.append(float(value))
    return values


def _python(function: ca.Function, inputs) -> dict[str, np.ndarray]:
    outputs = function.call([ca.DM(a) for a in inputs])
    return {
        function.name_out(k): np.asarray(out, dtype=float).ravel(order="F")
        for k, out in enumerate(outputs)
    }


def _flat(value) -> np.ndarray:
    return np.asarray(value, dtype=float).ravel(order="F")


def _compare(label: str, function: ca.Function, inputs, printed) -> None:
    expected = _python(function, inputs)
    for name, reference in expected.items():
        got = np.array(printed[function.name(), name])
        assert got.shape == reference.shape, (function.name(), name)
        assert np.all(np.isfinite(reference)), (function.name(), name)
        error = np.abs(got - reference) / np.maximum(np.abs(reference), FLOOR)
        np.testing.assert_array_less(error, RTOL, err_msg=f"{label}: {function.name()}.{name}")


def _perturbed(signature, example, rng, far: bool):
    """Inputs near the example ones (relative changes for parameters and gains); ``far``
    moves the reference 10 m away, turns it by 2.5 rad and spins the body at several rad/s,
    so that the speed, tilt and allocation limits are active."""
    inputs = []
    for port, values in zip(signature.inputs, example, strict=True):
        values = np.array(values, dtype=float)
        relative = values * (1 + 0.02 * rng.standard_normal(values.shape))
        if port.name in ("p", "p_ctrl", "gains", "health"):
            values = relative
        else:
            values = relative + 0.05 * rng.standard_normal(values.shape)
        if far and port.name == "ref":
            values[0:3] += (8.0, -6.0, 4.0)
            values[9] += 2.5
        if far and port.name in ("x", "y"):
            values[9:12] += (6.0, -6.0, 3.0)  # body rates far off: the allocation saturates
        inputs.append(values)
    return inputs


# ----------------------------------------------------------------- accuracy
@pytest.mark.parametrize(("vehicle", "kind"), CASES)
def test_compiled_outputs_equal_python(exports, vehicle, kind, tmp_path):
    result = exports[vehicle, kind]
    rng = np.random.default_rng(7)
    label = f"{vehicle}/{kind}"
    # The example inputs written into main.c (the program run without arguments).
    printed = _run(result)
    for function, example in zip(result.functions, result.example_inputs, strict=True):
        _compare(label, function, example, printed)
    # Perturbed inputs passed through a file, near the example and far from it.
    for signature, function, example in zip(
        result.signatures, result.functions, result.example_inputs, strict=True
    ):
        for far in (False, True):
            inputs = _perturbed(signature, example, rng, far)
            path = tmp_path / f"{signature.name}_{far}.txt"
            path.write_text("\n".join(repr(float(v)) for a in inputs for v in a) + "\n")
            _compare(label, function, inputs, _run(result, signature.name, str(path)))


@pytest.mark.parametrize(("vehicle", "kind"), CASES)
def test_generated_code_is_self_contained(exports, vehicle, kind):
    result = exports[vehicle, kind]
    local = {path.name for path in result.files}
    for path in result.files:
        if path.suffix not in (".c", ".h"):
            continue
        for line in path.read_text().splitlines():
            match = re.match(r"\s*#\s*include\s*([<\"])([^>\"]+)[>\"]", line)
            if match:
                system, name = match.group(1) == "<", match.group(2)
                assert (name in ALLOWED_HEADERS) if system else (name in local), (path, line)
    # The preprocessor's own list of every header it opened: none from CasADi.
    deps = subprocess.run(
        [GCC, "-std=c99", "-M", "main.c", result.files[0].name],
        cwd=result.directory,
        env=_clean_env(),
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "casadi" not in deps.replace(result.files[0].name, "").replace("rotoropt_", "")


# ---------------------------------------------------------- documentation
@pytest.mark.parametrize(("vehicle", "kind"), CASES)
def test_documented_ports_match_the_functions(exports, vehicle, kind):
    result = exports[vehicle, kind]
    header = result.files[1].read_text()
    for signature, function in zip(result.signatures, result.functions, strict=True):
        assert signature.name == function.name()
        assert [p.name for p in signature.inputs] == list(function.name_in())
        assert [p.name for p in signature.outputs] == list(function.name_out())
        for k, port in enumerate(signature.inputs):
            assert function.sparsity_in(k).is_dense()
            assert port.size == function.numel_in(k)
            assert not port.entries or len(port.entries) == port.size
        for k, port in enumerate(signature.outputs):
            assert function.sparsity_out(k).is_dense()
            assert port.size == function.numel_out(k)
        assert str(signature) in header
        assert re.search(rf"\b{signature.name}\(const casadi_real\*\* arg", header)
    for port in result.signatures[0].inputs:
        if port.name in ("x", "y"):
            names = [entry.split()[0] for entry in port.entries[:12]]
            assert names == list(rotoropt.model.STATE_NAMES)  # CONVENTIONS.md order


def test_gains_file_sets_the_example_gains_and_rates(tmp_path, models):
    model = models("crazyflie")
    gains = default_gains(model).with_values(pos_p_x=0.8125)
    gains = rotoropt.PidGains(gains.values, outer_rate=50.0, inner_rate=250.0)
    path = save_gains(gains, tmp_path / "gains.toml")
    result = export_c(model, "controller", tmp_path / "out", gains=path)
    assert [s.rate for s in result.signatures] == [50.0, 250.0]
    loaded = load_gains(path, base=default_gains(model))  # degrees in the file: not bitwise
    np.testing.assert_array_equal(result.example_inputs[0][3], loaded.vector())
    assert "0.8125" in (tmp_path / "out" / "main.c").read_text()


def test_controller_is_the_closed_loop_controller(tmp_path, models):
    """One outer and one inner update then the speed loop, as exported, equal the
    closed loop's own controller (outer and inner rate equal so one period = one of each)."""
    model = models("hexacopter")
    gains = rotoropt.PidGains(default_gains(model).values, outer_rate=500.0, inner_rate=500.0)
    result = export_c(model, "controller", tmp_path / "c", gains=gains, motors=True, dt=2e-3)
    outer, inner, speed = result.functions
    loop = ClosedLoop.for_gains(model, gains, dt=2e-3, motors=True, log=True)
    ref = np.array([1.0, -0.5, -2.0, 0.2, 0.0, 0.1, 0.0, 0.0, 0.0, 0.4, 0.1])
    x = initial_state(model, None, np.zeros(11), True)
    x[3:12] += np.linspace(-0.1, 0.1, 9)
    xc = initial_controller_state(loop, x, np.zeros(11), x[12:])
    health = np.linspace(0.8, 1.0, model.n_rotors)
    p = model.parameters.values
    out = loop.period(x, xc, np.zeros(2), ref, gains.vector(), p, p, np.zeros(3), health, 0)
    xc_outer = outer(x[:12], xc, ref, gains.vector())[0]
    xc_inner, omega_cmd = inner(x[:12], xc_outer, gains.vector(), health)[:2]
    volts = speed(omega_cmd, x[12:], gains.vector())
    voltage_rows = loop.log_layout()["voltage"]
    # The same CasADi operations on the same numbers: equal to rounding.
    np.testing.assert_allclose(_flat(xc_inner), _flat(out[1]), rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(_flat(volts), _flat(out[3][voltage_rows, 0]), rtol=1e-13, atol=1e-13)


# ------------------------------------------------------------------ the CLI
def test_cli_writes_the_same_code_as_the_library(exports, tmp_path, capsys):
    out = tmp_path / "dyn"
    status = cli.main(["export", "crazyflie", "--what", "dynamics", "--out", str(out), "--motors"])
    assert status == 0
    printed = capsys.readouterr().out
    assert "dynamics_step(x[12], omega[4]) -> (x_next[12])" in printed
    library = exports["crazyflie", "dynamics"]
    for path in library.files:
        assert (out / path.name).read_text() == path.read_text()
    assert (out / "Makefile").read_text().count("\t$(CC) $(CFLAGS)") == 1
    assert _KINDS == EXPORT_KINDS


def test_cli_unknown_kind_exits_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as error:
        cli.main(["export", "crazyflie", "--what", "plant", "--out", str(tmp_path / "x")])
    assert error.value.code == 2
    assert "invalid choice: 'plant'" in capsys.readouterr().err
    with pytest.raises(ExportError, match="what = 'plant'"):
        export_c("crazyflie", "plant", tmp_path / "y")


@pytest.mark.parametrize("dt", ["0", "-0.001", "nan"])
def test_cli_non_positive_dt_exits_2(tmp_path, capsys, dt):
    out = tmp_path / "x"
    status = exit_code(["export", "crazyflie", "--what", "dynamics", "--out", str(out), "--dt", dt])
    assert status == 2  # refused by argparse before anything is built
    assert "argument --dt:" in capsys.readouterr().err
    assert not out.exists()


def test_cli_refuses_a_non_empty_directory_without_force(tmp_path, capsys):
    out = tmp_path / "busy"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    args = ["export", "crazyflie", "--what", "controller", "--out", str(out)]
    assert cli.main(args) == 2
    assert "--force" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    assert cli.main([*args, "--force"]) == 0
    assert (out / "notes.txt").read_text() == "mine"
    assert (out / "rotoropt_controller.h").exists()


def test_cli_rejects_gains_for_dynamics_and_blade_element_vehicles(tmp_path, capsys):
    args = ["export", "crazyflie", "--what", "dynamics", "--out", str(tmp_path / "a")]
    assert cli.main([*args, "--gains", str(tmp_path / "g.toml")]) == 2
    assert "gains apply" in capsys.readouterr().err
    bemt = str(os.path.join(os.path.dirname(__file__), "data", "bemt-quad.toml"))
    assert cli.main(["export", bemt, "--what", "dynamics", "--out", str(tmp_path / "b")]) == 2
    assert "blade-element" in capsys.readouterr().err
