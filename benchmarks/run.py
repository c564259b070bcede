"""Run every benchmark section and write ``docs/benchmarks.md``.

    python benchmarks/run.py                       # full run (5-30 min; a quiet machine)
    python benchmarks/run.py --quick               # tiny sizes: checks that every section runs
    python benchmarks/run.py --no-peers            # without multirotor, rotorpy, torch, tinympc
    python benchmarks/run.py --out FILE            # write elsewhere
    python benchmarks/run.py --compare OLD.md      # also print new / old for every row

The peers come with the bench extra (``pip install -e '.[bench]'``); torch (CPU build)
is optional and enables rotorpy's batched simulator. A section that needs a peer that
is not installed (or ``--no-peers``) is skipped with one line. A section that fails is
marked in the file with its error (traceback on stderr), the others are kept, and the
exit status is 1. The file is written atomically, once, at the end.
"""

from __future__ import annotations

import argparse
import importlib
import math
import shlex
import sys
import time
import traceback
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks import compare  # noqa: E402
from benchmarks.report import (  # noqa: E402
    FIGURES_HEADING,
    Figure,
    Measured,
    atomic_write,
    figures_from_rows,
    figures_table,
    git_commit,
    load_average,
    machine_lines,
    speed_table,
)

PEERS = ("multirotor", "rotorpy", "torch", "tinympc")
"""Optional packages: the peers of the bench extra, torch for rotorpy's batch, and
TinyMPC for the MPC section's baseline row."""
BENCH_EXTRA = "pip install -e '.[bench]'"
_INSTALL = {"torch": "torch is optional, not in the bench extra: pip install torch"}


def _how_to_install(names: Sequence[str]) -> str:
    return "; ".join(dict.fromkeys(_INSTALL.get(name, BENCH_EXTRA) for name in names))


@dataclass(frozen=True)
class Section:
    """One ``## title`` of the file: ``run(quick, peers) -> Measured``.

    ``requires``: peer packages without which the section is skipped. ``peers`` is the
    set of :data:`PEERS` that imported (empty with ``--no-peers``); a section with
    optional peer rows leaves out those whose package is missing.
    """

    title: str
    run: Callable[[bool, frozenset], Measured]
    requires: tuple[str, ...] = ()


@dataclass(frozen=True)
class Outcome:
    section: Section
    status: str
    """"ok", "skipped", "failed" or "not run" (interrupted)."""
    measured: Measured
    seconds: float
    load: tuple[float, float]
    """1-minute load average before and after."""


# ------------------------------------------------------------------ the sections
def _missing_rows(wanted: Sequence[str], peers: Collection[str]) -> list[str]:
    missing = [name for name in wanted if name not in peers]
    if not missing:
        return []
    names = " and ".join(missing)
    return ["", f"Peer rows not run: {names} not available ({_how_to_install(missing)})."]


def _agreement(quick: bool, peers: frozenset) -> Measured:
    from benchmarks import agreement

    rows = agreement.run_all()
    lines = [
        f"Same vehicle, same initial state, same constant rotor speeds, {agreement.DURATION:g} s,"
        f" compared every {agreement.SAMPLE * 1e3:g} ms in rotoropt's frames. rotoropt: cvodes"
        " at 1e-12. rotorpy: its `Multirotor.step` with solve_ivp DOP853 at 1e-12. multirotor:"
        " its public `dxdt_speeds` integrated with DOP853 at 1e-12, and its own `step_speeds`"
        " (which rounds the state to 4 decimals every step; see docs/peers.md). Differences,"
        " not timings: the same in every run.",
        "",
        "| vehicle | peer | peer run | hover Omega (rad/s) | hover rel. diff | max position"
        " diff (m) | max attitude diff (rad) | max velocity diff (m/s) | max rate diff (rad/s)"
        " | max pitch (deg) | travel (m) |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['vehicle']} | {r['peer']} | {r['how']} | {r['hover_rotoropt']:.2f} | "
            f"{r['hover_rel_diff']:.1e} | {r['position']:.2e} | {r['attitude']:.2e} | "
            f"{r['velocity']:.2e} | {r['rates']:.2e} | {math.degrees(r['max_pitch']):.1f} | "
            f"{r['travel']:.2f} |"
        )
    return Measured(lines)


def _speed_section(name: str, function: str, wanted: tuple[str, ...], module: str = "speed"):
    def run(quick: bool, peers: frozenset) -> Measured:
        fn = getattr(importlib.import_module(f"benchmarks.{module}"), function)
        rows = fn(quick=quick, peers_here=peers) if wanted else fn(quick=quick)
        return Measured(
            speed_table(rows) + _missing_rows(wanted, peers), figures_from_rows(name, rows)
        )

    return run


def _module_section(module: str, *, with_peers: bool = False):
    """A section whose module has ``run(quick) -> {"markdown", "figures", ...}`` (or
    ``run(quick, peers)`` with ``with_peers``: its optional peer rows)."""

    def run(quick: bool, peers: frozenset) -> Measured:
        function = importlib.import_module(f"benchmarks.{module}").run
        result = function(quick, peers) if with_peers else function(quick)
        text = result["markdown"]
        lines = text.splitlines() if isinstance(text, str) else list(text)
        return Measured(lines, list(result["figures"]))

    return run


SECTIONS = (
    Section("Physical agreement", _agreement, requires=("multirotor", "rotorpy")),
    Section(
        "Open-loop dynamics",
        _speed_section("open-loop dynamics", "open_loop", ("multirotor", "rotorpy")),
    ),
    Section("Closed loop", _module_section("closed_loop")),
    Section(
        "Peers with their own controllers",
        _speed_section("peer closed loop", "closed_loop_peers", ()),
        requires=("multirotor", "rotorpy"),
    ),
    Section(
        "Batched vehicles",
        _speed_section("batched vehicles", "batched", ("rotorpy", "torch"), module="batched"),
    ),
    Section(
        "Trim and linearisation",
        _speed_section("trim and linearisation", "trim_linearise", (), module="trim"),
    ),
    Section("MPC solve time", _module_section("mpc", with_peers=True)),
    Section("PID tuning", _module_section("tuning")),
    Section("Start-up time", _module_section("startup")),
    Section("Sweeps", _module_section("sweep")),
)


# ------------------------------------------------------------------ running them
def available_peers(no_peers: bool) -> tuple[frozenset, dict[str, str]]:
    """``(imported peers, {missing peer: why})``; ``--no-peers`` leaves all out."""
    if no_peers:
        return frozenset(), {name: "--no-peers" for name in PEERS}
    found, missing = set(), {}
    for name in PEERS:
        try:
            importlib.import_module(name)
        except Exception as error:  # a broken install is as good as none: say why
            missing[name] = f"{type(error).__name__}: {error}".splitlines()[0]
        else:
            found.add(name)
    return frozenset(found), missing


def _skip_line(absent: Sequence[str], missing: dict[str, str]) -> str:
    """Why a peer section is skipped: ``--no-peers``, or which import failed and how."""
    names = " and ".join(absent)
    if all(missing.get(name) == "--no-peers" for name in absent):
        return f"Skipped (--no-peers): needs {names}, from the bench extra."
    why = "; ".join(missing.get(name, "not installed") for name in absent)
    return f"Skipped: needs {names}, which did not import ({why}); {_how_to_install(absent)}."


def _failure_line(error: BaseException) -> str:
    """The mark of a failed section: the error and the line that raised it."""
    where = traceback.extract_tb(error.__traceback__)[-1]
    message = (str(error).splitlines() or [""])[0]
    return (
        f"**FAILED**: `{type(error).__name__}: {message}` at {Path(where.filename).name}:"
        f"{where.lineno} (full traceback on stderr). The other sections were measured."
    )


def execute(
    sections: Sequence[Section], quick: bool, peers: frozenset, missing: dict[str, str]
) -> list[Outcome]:
    """Every section in turn; a failure is recorded and the next section runs."""
    outcomes: list[Outcome] = []
    for k, section in enumerate(sections):
        before = load_average()[0]
        start = time.perf_counter()
        absent = [name for name in section.requires if name not in peers]
        if absent:
            line = _skip_line(absent, missing)
            print(f"[{section.title}] {line}", flush=True)
            outcomes.append(Outcome(section, "skipped", Measured([line]), 0.0, (before, before)))
            continue
        print(f"[{section.title}] running ...", flush=True)
        try:
            measured, status = section.run(quick, peers), "ok"
        except KeyboardInterrupt:
            note = Measured(["**Not run: the benchmark run was interrupted.**"])
            outcomes += [Outcome(s, "not run", note, 0.0, (before, before)) for s in sections[k:]]
            print("interrupted: writing what was measured", file=sys.stderr, flush=True)
            break
        except Exception as error:
            print(f"[{section.title}] FAILED:", file=sys.stderr, flush=True)
            traceback.print_exc()
            measured, status = Measured([_failure_line(error)]), "failed"
        seconds = time.perf_counter() - start
        outcomes.append(Outcome(section, status, measured, seconds, (before, load_average()[0])))
        print(f"[{section.title}] {status} in {seconds:.0f} s", flush=True)
    return outcomes


def render(outcomes: Sequence[Outcome], *, quick: bool, machine: list[str]) -> str:
    figures = [f for o in outcomes for f in o.measured.figures]
    lines = [
        "# Benchmarks",
        "",
        "Generated by `python benchmarks/run.py` (the exact command is under Machine). Every "
        "speed figure is the median of repeated runs in this one process with its "
        "interquartile range (25th - 75th percentile); every ratio compares two medians "
        "measured in the same run (rotoropt's rate over the peer's: > 1, rotoropt faster). "
        "Peers: multirotor 0.5.0, rotorpy 3.0.0 (the bench extra), python-control. See "
        "docs/peers.md for how the vehicles and states are converted. "
        "`python benchmarks/run.py --compare OLD.md` prints the ratio of every figure to an "
        "earlier run's, to show a change's effect on the same machine."
        + (" **Quick run: tiny sizes, for checking that the code runs only.**" if quick else ""),
        "",
        "## Machine",
        "",
        *machine,
        "",
        "| section | status | time (s) | 1-min load before / after |",
        "|---|---|---:|---|",
    ]
    for o in outcomes:
        lines.append(
            f"| {o.section.title} | {o.status} | {o.seconds:.0f} | "
            f"{o.load[0]:.2f} / {o.load[1]:.2f} |"
        )
    for o in outcomes:
        lines += ["", f"## {o.section.title}", "", *o.measured.lines]
    lines += [
        "",
        FIGURES_HEADING,
        "",
        "Every figure above in one table (what `--compare` reads): median and interquartile "
        "range (q1 - q3) over `runs` repeats; `runs` 1 is a single measurement.",
        "",
        *figures_table(figures),
        "",
    ]
    return "\n".join(lines)


def _command(argv: Sequence[str]) -> str:
    return shlex.join(["python", "benchmarks/run.py", *argv])


def main(argv: list[str] | None = None, *, sections: Sequence[Section] = SECTIONS) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny sizes: check every section")
    parser.add_argument(
        "--no-peers", action="store_true", help="skip multirotor/rotorpy/torch/tinympc"
    )
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "benchmarks.md")
    parser.add_argument(
        "--compare", type=Path, metavar="OLD.md", help="print new / old medians per row"
    )
    args = parser.parse_args(argv)
    old: list[Figure] | None = None
    if args.compare is not None:  # read now: OLD.md may be the file this run replaces
        try:
            old = compare.read_figures(args.compare.read_text(), source=str(args.compare))
        except (OSError, ValueError) as error:
            parser.error(f"--compare {args.compare}: {error}")
    started, commit = time.time(), git_commit(ROOT)
    load_before = load_average()
    peers, missing = available_peers(args.no_peers)
    if missing and not args.no_peers:
        print(f"peers not available: {', '.join(missing)} ({_how_to_install(missing)})")
    outcomes = execute(sections, args.quick, peers, missing)
    machine = machine_lines(
        commit=commit,
        command=_command(argv),
        load_before=load_before,
        load_after=load_average(),
        started=started,
    )
    text = render(outcomes, quick=args.quick, machine=machine)
    if old is not None:
        new = [f for o in outcomes for f in o.measured.figures]
        table = compare.compare_lines(old, new)
        text += "\n".join(["", f"## Compared with {args.compare}", "", *table, ""])
        print("\n".join(table))
    atomic_write(args.out, text)
    failed = [o.section.title for o in outcomes if o.status in ("failed", "not run")]
    print(f"wrote {args.out}" + (f"; FAILED or not run: {', '.join(failed)}" if failed else ""))
    if any(o.status == "not run" for o in outcomes):
        return 130
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
