"""The benchmark harness (``benchmarks/run.py``) runs, keeps what it measured, and compares.

The smoke test runs the README's benchmark command at tiny sizes without the peers
(``--quick --no-peers``), as a user would, and checks the file it writes: every section
is there, every table's numbers are finite, the figures are the expected rows. Speed
itself is never asserted (speed belongs to benchmarks/, not to unit tests).
"""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks import compare, run  # noqa: E402
from benchmarks.report import Figure, Measured, atomic_write, summary  # noqa: E402

_QUICK_FIGURES = {
    "open-loop dynamics": {
        "rotoropt, per call",
        "rotoropt, Function.buffer",
        "rotoropt, mapaccum",
        "rotoropt, compiled C + buffer",
        "rotoropt, compiled C + mapaccum",
    },
    "closed loop": {
        "SX VM, one mapaccum call (heun)",
        "compiled, one mapaccum call (heun)",
        "compiled batch, as fly_batch runs it (heun)",
        "gcc compile, logged (heun)",
        "gcc compile, lean (heun)",
        "rotoropt.fly, SX VM",
        "rotoropt.fly_batch, SX VM",
    },
    "batched vehicles": {
        "rotoropt, Function.map (2 threads)",
        "rotoropt, Function.map (2 threads) + bound buffers",
        "rotoropt, mapaccum mapped (2 threads) + bound buffers",
    },
    "trim and linearisation": {
        "rotoropt.trim + linearize",
        "rotoropt.trim (Trimmer built once) + linearize",
        "python-control find_operating_point + linearize",
    },
    "MPC": {
        f"{controller}, {what}"
        for controller in (
            "linear MPC, 12 states (lag off, ideal actuators)",
            "linear MPC, 12 + 4 states (default)",
            "linear MPC, 12 + 4 states, OSQP every step (solver='osqp')",
            "linear MPC, 12 + 4 states, LTV (linearisation='plan')",
            # The TinyMPC row is a peer's: left out with --no-peers.
            "sparse-OSQP baseline, 12 + 4 states (same QP, not condensed)",
            "nonlinear MPC RTI, 12 states (lag off, ideal actuators)",
            "nonlinear MPC RTI, 12 + 4 states (default)",
            "nonlinear MPC RTI, 12 + 4 states, previous path (8 inflow steps, OSQP every step)",
        )
        for what in ("time per control step", "build")
    }
    | {f"LTV {mode}, time per control step" for mode in ("hover", "plan")}
    | {
        f"NMPC {route}, time per step after the fault"
        for route in ("Riccati route (default)", "OSQP every step")
    },
    "sweeps": {
        "sweep in-process, 1 thread",
        "sweep in-process, 2 threads",
        "sweep on LocalCluster, 1 worker",
        "sweep on LocalCluster, 2 workers",
    },
    "PID tuning": {
        "tune_pid wall, cold cache (compile)",
        "tune_pid wall, warm cache",
        "one cost evaluation",
        "one cost + reverse-mode gradient",
    },
    "start-up": {
        f"`{command}`"
        for command in (
            "import numpy, casadi",
            "import rotoropt",
            "rotoropt --help",
            "rotoropt show crazyflie",
        )
    },
}
"""(section -> measures) of a ``--quick --no-peers`` run; batched: for 1 and 10 vehicles."""

_NUMBER = re.compile(r"[-+]?(\d[\d,]*\.?\d*|\.\d+)(e[-+]?\d+)?", re.IGNORECASE)


def _tables(text: str) -> list[list[list[str]]]:
    """Every markdown table of ``text``: its rows (header first, rule row left out)."""
    tables, current = [], []
    for line in [*text.splitlines(), ""]:
        if line.startswith("|"):
            if not set(line) <= set("|-: "):
                current.append([c.strip() for c in line.strip().strip("|").split("|")])
        elif current:
            tables.append(current)
            current = []
    return tables


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    """The README's benchmark command at tiny sizes, without peers, in a scratch folder."""
    folder = tmp_path_factory.mktemp("bench")
    out = folder / "benchmarks.md"
    env = {**os.environ, "ROTOROPT_CACHE_DIR": str(folder / "cache"), "MPLBACKEND": "Agg"}
    done = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "run.py"), "--quick", "--no-peers"]
        + ["--out", str(out)],
        capture_output=True,
        text=True,
        env=env,
        cwd=folder,
        # A guard against a hang, not a speed check: the run takes ~40 s on 2 busy cores.
        timeout=900,
    )
    return done, out


def test_quick_run_exits_zero_without_traceback(quick_run):
    done, out = quick_run
    assert done.returncode == 0, done.stdout + done.stderr
    assert "Traceback" not in done.stderr, done.stderr
    # The two peer-only sections are skipped with one line each, naming the reason.
    skips = [line for line in done.stdout.splitlines() if "Skipped (--no-peers)" in line]
    assert len(skips) == 2, done.stdout
    assert out.exists()
    assert not [p for p in out.parent.iterdir() if p.name.endswith(".tmp")]


def test_quick_run_has_every_section_and_the_machine(quick_run):
    _, out = quick_run
    text = out.read_text()
    for section in run.SECTIONS:
        assert f"## {section.title}" in text.splitlines()
    assert text.count("Skipped (--no-peers): needs multirotor and rotorpy") == 2
    assert "FAILED" not in text
    machine = text.split("## Machine", 1)[1].split("\n## ", 1)[0]
    for needed in ("CPU:", "logical cores", "Load average", "before", "after", "CPython"):
        assert needed in machine
    for package in ("numpy", "casadi", "osqp", "control", "multirotor not installed"):
        assert package in machine
    assert f"`python benchmarks/run.py --quick --no-peers --out {out}`" in machine


def test_quick_run_figures_are_the_expected_rows_and_finite(quick_run):
    _, out = quick_run
    figures = compare.read_figures(out.read_text())
    found: dict[str, set[str]] = {}
    for f in figures:
        found.setdefault(f.section, set()).add(f.measure)
        assert math.isfinite(f.median) and f.median > 0, f
        assert f.q1 <= f.median <= f.q3, f
        assert f.runs >= 1
    assert found == _QUICK_FIGURES
    cases = {f.case for f in figures if f.section == "batched vehicles"}
    assert cases == {f"{n} x hummingbird, RK4 dt = 1 ms" for n in (1, 10)}
    # Every (section, case, measure) once: --compare matches rows on it.
    assert len({f.key for f in figures}) == len(figures)


def test_quick_run_tables_hold_only_finite_numbers(quick_run):
    _, out = quick_run
    tables = _tables(out.read_text())
    assert len(tables) >= 8
    for table in tables:
        width = len(table[0])
        for row in table[1:]:
            assert len(row) == width, row
            for cell in row:
                assert not re.search(r"\b(nan|inf|n/a)\b", cell, re.IGNORECASE), row
                for match in _NUMBER.finditer(cell):
                    assert math.isfinite(float(match.group().replace(",", ""))), row
    # The ratio to python-control is measured in the same run and present.
    trim = next(t for t in tables if "rotoropt.trim + linearize" in str(t))
    assert re.search(r"\d x python-control", trim[1][-1])


# --------------------------------------------------------------- failure handling
def _figure(median: float) -> Figure:
    return Figure("fake", "case", "measure", "steps/s", median, 0.9 * median, 1.1 * median, 3)


def _section(title: str, result, requires=()) -> run.Section:
    def body(quick: bool, peers: frozenset) -> Measured:
        if isinstance(result, Exception):
            raise result
        return Measured([f"measured {title}"], [result])

    return run.Section(title, body, requires=requires)


def test_a_failed_section_is_marked_and_the_others_kept(tmp_path, capsys):
    out = tmp_path / "benchmarks.md"
    out.write_text("an earlier run\n")
    sections = (
        _section("First", _figure(2.0)),
        _section("Broken", KeyError("vehicles")),
        _section("Last", Figure("fake", "case", "other", "s", 1.0, 1.0, 1.0, 1)),
    )
    status = run.main(["--out", str(out), "--no-peers"], sections=sections)
    assert status == 1
    text = out.read_text()
    assert "measured First" in text and "measured Last" in text
    assert "**FAILED**: `KeyError: 'vehicles'`" in text
    assert "| Broken | failed |" in text
    assert {f.measure for f in compare.read_figures(text)} == {"measure", "other"}
    assert "Traceback" in capsys.readouterr().err  # the full traceback goes to stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["benchmarks.md"]


def test_a_missing_peer_skips_its_section_with_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(run, "PEERS", ("rotoropt_test_absent_peer",))
    peers, missing = run.available_peers(no_peers=False)
    assert peers == frozenset()
    assert "ModuleNotFoundError" in missing["rotoropt_test_absent_peer"]
    sections = (_section("Peer", _figure(1.0), requires=("rotoropt_test_absent_peer",)),)
    outcomes = run.execute(sections, False, peers, missing)
    assert [o.status for o in outcomes] == ["skipped"]
    (line,) = outcomes[0].measured.lines
    assert "rotoropt_test_absent_peer" in line and "pip install -e '.[bench]'" in line
    captured = capsys.readouterr()
    assert captured.out.count("\n") == 1 and "Traceback" not in captured.err


def test_atomic_write_leaves_the_old_file_when_writing_fails(tmp_path):
    out = tmp_path / "benchmarks.md"
    out.write_text("old\n")
    with pytest.raises(TypeError):
        atomic_write(out, 12345)  # not text: the write into the temporary file fails
    assert out.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["benchmarks.md"]
    atomic_write(out, "new\n")
    assert out.read_text() == "new\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["benchmarks.md"]


# --------------------------------------------------------------------- --compare
def test_compare_prints_new_over_old_for_rows_in_both(tmp_path, capsys):
    old = tmp_path / "old.md"
    assert run.main(["--out", str(old), "--no-peers"], sections=(_section("A", _figure(2.0)),)) == 0
    capsys.readouterr()
    new = tmp_path / "new.md"
    sections = (
        _section("A", _figure(3.0)),
        _section("B", Figure("fake", "case", "new row", "s", 1.0, 1.0, 1.0, 1)),
    )
    argv = ["--out", str(new), "--no-peers", "--compare", str(old)]
    assert run.main(argv, sections=sections) == 0
    printed = capsys.readouterr().out
    assert "| fake | case | measure | 2 | 3 | steps/s | 1.500 | faster |" in printed
    assert "new row" not in printed
    assert "1 rows in both; 1 only in the new run, 0 only in the old (runs of" in printed
    assert "## Compared with" in new.read_text()
    # The same table from the two files, without a run.
    assert compare.main([str(old), str(new)]) == 0
    assert "| 1.500 | faster |" in capsys.readouterr().out


def test_compare_verdicts_follow_the_unit_and_the_spread():
    def duration(m):
        return Figure("s", "c", "t", "ms", m, m, m, 5)

    assert compare._verdict(_figure(2.0), _figure(2.3)) == "IQRs overlap"  # 1.8-2.2, 2.07-2.53
    assert compare._verdict(_figure(2.0), _figure(1.0)) == "slower"
    assert compare._verdict(_figure(2.0), _figure(2.5)) == "faster"  # 1.8-2.2, 2.25-2.75
    assert compare._verdict(duration(2.0), duration(1.0)) == "faster"
    assert compare._verdict(duration(2.0), duration(3.0)) == "slower"
    single = Figure("s", "c", "t", "s", 1.0, 1.0, 1.0, 1)
    assert compare._verdict(single, duration(3.0)) == "too few runs to tell"


def test_compare_rejects_a_file_without_figures_before_running(tmp_path, capsys):
    old = tmp_path / "old.md"
    old.write_text("# Benchmarks\n\nno table here\n")
    ran = []
    section = run.Section("A", lambda quick, peers: ran.append(1) or Measured([]))
    with pytest.raises(SystemExit) as exit_info:
        argv = ["--out", str(tmp_path / "new.md"), "--no-peers", "--compare", str(old)]
        run.main(argv, sections=(section,))
    assert exit_info.value.code == 2
    assert "has no '## All figures' table" in capsys.readouterr().err
    assert ran == [] and not (tmp_path / "new.md").exists()


def test_summary_is_the_median_and_interquartile_range():
    s = summary([4.0, 1.0, 3.0, 2.0, 5.0])
    assert (s["median"], s["q1"], s["q3"], s["runs"]) == (3.0, 2.0, 4.0, 5)
    with pytest.raises(ValueError, match="no measurements"):
        summary([])
