"""C code generation of the closed loop: the compiled run, the SX virtual machine and a plain
Python loop over the same period Function agree; the disk cache is keyed by the code."""

import os
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import rotoropt
from rotoropt._util import codegen as _codegen
from rotoropt.pid._gains import default_gains
from rotoropt.references import step
from rotoropt.sim._fly import fly
from rotoropt.sim._setup import initial_controller_state, initial_state, loop_for

pytestmark = pytest.mark.skipif(_codegen.compiler() is None, reason="no C compiler")


@pytest.fixture(scope="module", autouse=True)
def cache(tmp_path_factory):
    """A private library cache for this module (never ~/.cache)."""
    folder = tmp_path_factory.mktemp("rotoropt-cache")
    old = os.environ.get("ROTOROPT_CACHE_DIR")
    os.environ["ROTOROPT_CACHE_DIR"] = str(folder)
    yield folder
    if old is None:
        del os.environ["ROTOROPT_CACHE_DIR"]
    else:
        os.environ["ROTOROPT_CACHE_DIR"] = old


@pytest.fixture(scope="module")
def model():
    return rotoropt.Model(rotoropt.load_vehicle("hummingbird"))


def _python_loop(model, reference, duration):
    """The flight as a Python loop calling the one-period Function (no mapaccum)."""
    gains = default_gains(model)
    loop = loop_for(model, gains, 1e-3, True, log=True)
    periods = int(round(duration / loop.period_time))
    starts = np.arange(periods) * loop.period_time
    refs = reference.sample(starts).as_array()
    start = refs[0].copy()
    start[0:3] = reference.step_from
    x = initial_state(model, None, start, True)
    xc = initial_controller_state(loop, x, start, rotoropt.analysis.hover_rotor_speeds(model))
    totals, states = np.zeros(2), [x]
    p = model.parameters.values
    for j in range(periods):
        out = loop.period(
            x,
            xc,
            totals,
            refs[j],
            gains.vector(),
            p,
            p,
            np.zeros(3 * loop.steps),
            np.ones(model.n_rotors),
            np.zeros(12 * loop.inner_per_outer),
        )
        x, xc, totals = (np.asarray(v, dtype=float).ravel() for v in out[:3])
        states.append(x)
    return np.array(states)


def test_compiled_vm_and_python_loop_agree(model):
    reference = step((1.0, -0.5, -1.0))
    compiled = fly(model, reference, duration=3.0, compiled=True)
    vm = fly(model, reference, duration=3.0, compiled=False)
    python = _python_loop(model, reference, 3.0)
    # Same operations in the same order (no fused multiply-add, -ffp-contract=off): the runs
    # agree to rounding; 1e-9 is the bound.
    np.testing.assert_allclose(compiled.state, vm.state, rtol=0, atol=1e-9)
    np.testing.assert_allclose(compiled.state[::10], python, rtol=0, atol=1e-9)
    np.testing.assert_allclose(compiled.energy, vm.energy, rtol=1e-12)


def test_compiled_batch_equals_the_vm_batch_and_single_flights(model):
    # The compiled period, mapaccum'd per flight and mapped over the flights (2 threads),
    # called through bound buffers, against the SX VM batch and single compiled flights;
    # the plants differ in mass so that a flight reading another's column would show.
    plants = np.tile(model.parameters.values, (3, 1))
    plants[:, 0] *= [0.9, 1.0, 1.15]
    references = [step((1.0, 0, 0)), step((0, 1.0, -0.5)), step((-0.5, 0, 0))]
    compiled = rotoropt.fly_batch(model, references, parameters=plants, duration=1.5, compiled=True)
    vm = rotoropt.fly_batch(model, references, parameters=plants, duration=1.5, compiled=False)
    # Same operations in the same order: agreement to rounding, within the 1e-9.
    np.testing.assert_allclose(compiled.state, vm.state, rtol=0, atol=1e-9)
    np.testing.assert_allclose(compiled.energy, vm.energy, rtol=1e-12)
    nominal = fly(model, references[1], duration=1.5, compiled=True)
    np.testing.assert_allclose(compiled.state[1], nominal.state[::10], rtol=0, atol=1e-9)


def test_cache_is_reused_and_keyed_by_code(model, cache):
    loop = loop_for(model, default_gains(model), 1e-3, True, log=True)
    first, second = {}, {}
    _codegen.compile_function(loop.period, timings=first)
    _codegen.compile_function(loop.period, timings=second)
    assert second["compile"] == 0.0 and second["library"] == first["library"]
    assert os.path.dirname(first["library"]) == str(cache)
    # Same name, other code: another library; both evaluate as their SX originals.
    x = ca.SX.sym("x")
    libraries = set()
    for k in (2.0, 3.0):
        tiny, timings = ca.Function("tiny", [x], [k * ca.sin(x)]), {}
        compiled = _codegen.compile_function(tiny, timings=timings)
        libraries.add(timings["library"])
        assert float(compiled(0.3)) == float(tiny(0.3))
    assert len(libraries) == 2


def test_without_compiler_falls_back_to_the_vm(model, monkeypatch):
    monkeypatch.setattr(_codegen, "compiler", lambda: None)
    fresh = rotoropt.Model(model.vehicle)  # no Functions cached for it yet
    result = fly(fresh, step((0.5, 0, 0)), duration=1.0)
    assert np.all(np.isfinite(result.state))
    fresh2 = rotoropt.Model(model.vehicle)
    with pytest.raises(RuntimeError, match="no C compiler"):
        fly(fresh2, step((0.5, 0, 0)), duration=1.0, compiled=True)


def test_compile_error_is_reported(model, monkeypatch, tmp_path):
    loop = loop_for(model, default_gains(model), 1e-3, True, log=True)
    with pytest.raises(rotoropt.errors.CompileError, match="failed"):
        _codegen.compile_function(loop.period, flags=("-no-such-flag",), directory=tmp_path)


def test_rotor_inertia_on_and_off_never_share_a_library(model):
    """Same Function name, other equations: the cache key (the generated C) tells them apart,
    and each compiled Function evaluates as its own model."""
    without = rotoropt.Model(model.vehicle, rotor_inertia=False)
    hover = rotoropt.analysis.hover_rotor_speeds(model)
    x = np.concatenate([[0, 0, 0, 1, 0, 0, 0.1, 0.2, 0.3, 1.0, -2.0, 0.5],
                        hover * [1.1, 0.9, 1.0, 1.0]])  # fmt: skip
    volts = 0.6 * model.v_max
    libraries, outputs = set(), []
    for m in (model, without):
        timings = {}
        compiled = _codegen.compile_function(m.dynamics_motors, timings=timings)
        libraries.add(timings["library"])
        out = np.asarray(compiled(x, volts), dtype=float).ravel()
        # -ffp-contract=off keeps the compiled rounding identical to the VM's.
        np.testing.assert_array_equal(out, np.asarray(m.dynamics_motors(x, volts)).ravel())
        outputs.append(out)
    assert len(libraries) == 2
    assert np.max(np.abs(outputs[0][9:12] - outputs[1][9:12])) > 1e-3


def test_generated_code_never_lands_in_the_working_directory(tmp_path, monkeypatch):
    """Threads generate code at once (the sweep's workers): the generator writes into its
    own folder, so the working directory, shared by all threads, stays untouched."""
    from concurrent.futures import ThreadPoolExecutor

    monkeypatch.chdir(tmp_path)
    x = ca.SX.sym("x")
    functions = [ca.Function(f"square_{k}", [x], [x**2 + k]) for k in range(8)]
    with ThreadPoolExecutor(4) as pool:
        sources = list(pool.map(_codegen.generate_code, functions))
    assert all(f"square_{k}" in source for k, source in enumerate(sources))
    assert list(tmp_path.iterdir()) == [] and Path.cwd() == tmp_path


def test_compiled_reverse_derivative_differentiates_the_loaded_function():
    """``reverse=True`` puts ``adj1_<name>`` in the library: the loaded Function's gradient
    inside an MX mapaccum (as the tuner unrolls its period) is the SX one to rounding,
    and without it the loaded Function cannot be differentiated."""
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p")
    step_fn = ca.Function("rev_check", [x, p], [ca.vertcat(ca.sin(x[1]) * p, x[0] * x[1])])
    q = ca.MX.sym("q")

    def gradient(f):
        roll = f.mapaccum("roll", 5, 1)
        out = roll(ca.DM([0.3, 0.7]), ca.repmat(q, 1, 5))[:, -1]
        return ca.Function("g", [q], [ca.gradient(ca.sum1(out), q)])(1.3)

    loaded = _codegen.compile_function(step_fn, reverse=True)
    assert float(gradient(loaded)) == pytest.approx(float(gradient(step_fn)), rel=1e-12)
    plain = _codegen.compile_function(step_fn)
    with pytest.raises(RuntimeError, match="Derivatives cannot be calculated"):
        gradient(plain)


def test_each_compile_is_logged_once_and_a_cache_hit_is_silent(caplog, tmp_path):
    """A first run can spend tens of seconds in gcc: the user sees which Function it was
    and how long it took (INFO on ``rotoropt.codegen``); loading from the cache says
    nothing."""
    x = ca.SX.sym("x")
    logged = ca.Function("logged_once", [x], [ca.cos(x) * x])
    with caplog.at_level("INFO", logger="rotoropt.codegen"):
        _codegen.compile_function(logged, directory=tmp_path)
        _codegen.compile_function(logged, directory=tmp_path)
    records = [r for r in caplog.records if r.name == "rotoropt.codegen"]
    assert len(records) == 1
    assert "compiled logged_once" in records[0].getMessage()
    assert str(tmp_path) in records[0].getMessage()


def test_the_cli_shows_compiles_on_stderr_and_keeps_stdout_clean(capsys, tmp_path):
    """``rotoropt fly ... --json`` on a cold cache: the compile lines go to stderr, named by
    the command, so stdout stays one JSON object; after the command the logger is as
    before (no handler, level unset)."""
    import logging

    from rotoropt.cli import _compiles_reported

    x = ca.SX.sym("x")
    logger = logging.getLogger("rotoropt.codegen")
    before = (list(logger.handlers), logger.level)
    with _compiles_reported("fly"):
        _codegen.compile_function(ca.Function("cli_shown", [x], [x**3]), directory=tmp_path)
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.startswith("rotoropt fly: compiled cli_shown (")
    assert (list(logger.handlers), logger.level) == before
