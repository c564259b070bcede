"""Command line of the comparison: ``python studies/pid_vs_mpc.py`` or ``rotoropt compare``.

Writes ``comparison.md`` and ``comparison.json`` to ``--out`` and the figures
``figures/comparison_<scenario>.png`` and ``figures/comparison_summary.png`` below it.
Progress (one line per scenario x controller, with elapsed time) goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import rotoropt
from rotoropt.files import atomic_write_text, study_folder

__all__ = ["add_arguments", "main", "run_study"]

_SHORT_OUT = "comparison-short"


def _gains_folders(extra: str | None) -> tuple[Path, ...]:
    """``--gains-dir``, else ``studies/gains`` under the working directory and the repository."""
    if extra is not None:
        return (Path(extra),)
    repository = Path(rotoropt.__file__).resolve().parents[1]
    return (Path.cwd() / "studies" / "gains", repository / "studies" / "gains")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The study's options (shared by the script and ``rotoropt compare``)."""
    parser.add_argument(
        "--full", action="store_true", help="all eight scenarios with full durations"
    )
    parser.add_argument(
        "--out",
        default=None,
        help=f"output folder (default: docs with --full, else ./{_SHORT_OUT})",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    parser.add_argument(
        "--gains-dir",
        default=None,
        help="folder with <preset>-tuned.toml (default: studies/gains)",
    )
    parser.add_argument(
        "--only", nargs="+", default=None, metavar="SCENARIO", help="run only these scenarios"
    )


def run_study(args: argparse.Namespace) -> int:
    """Run the study for parsed ``args`` (see :func:`add_arguments`); returns 0."""
    # Imported here so that `rotoropt --help` (which registers these options) stays fast.
    from .controllers import CONTROLLERS, GainsSource, TunedGains
    from .report import markdown, scenario_figure, summary_figure
    from .runs import fly_one
    from .scenarios import scenarios

    began = time.perf_counter()
    out = study_folder(args.out, args.full, _SHORT_OUT)
    figures = out / "figures"
    figures.mkdir(parents=True, exist_ok=True)

    def progress(text: str) -> None:
        if not args.quiet:
            elapsed = time.perf_counter() - began
            print(f"[pid_vs_mpc {elapsed:6.1f} s] {text}", file=sys.stderr, flush=True)

    chosen = scenarios(full=args.full)
    if args.only:
        known = {s.name for s in scenarios(full=True)}
        unknown = sorted(set(args.only) - known)
        if unknown:
            raise ValueError(f"--only {unknown}: unknown scenario; choose from {sorted(known)}")
        chosen = [s for s in scenarios(full=True) if s.name in args.only]
    progress(
        f"{'full' if args.full else 'short'} setting: {len(chosen)} scenarios x "
        f"{len(CONTROLLERS)} controllers, output in {out}"
    )
    # Tuning here takes minutes, so only the full setting does it when no file exists.
    tuned = TunedGains(_gains_folders(args.gains_dir), allow_tuning=args.full, progress=progress)
    gains_used: dict[str, GainsSource | None] = {}
    runs = {}
    for scenario in chosen:
        model = rotoropt.Model(scenario.vehicle)
        preset = scenario.preset
        if preset not in gains_used:
            gains_used[preset] = tuned.get(scenario.vehicle, preset)
        sources = {
            "pid": GainsSource(rotoropt.default_gains(model), "default", "rotoropt.default_gains"),
            "pid_tuned": gains_used[preset],
        }
        for spec in CONTROLLERS:
            start = time.perf_counter()
            run = fly_one(scenario, spec, model, sources.get(spec.key))
            runs[(scenario.name, spec.key)] = run
            took = time.perf_counter() - start
            if run.status == "ok":
                m = run.metrics
                summary = (
                    f"RMSE {1e3 * m['rmse']:.2f} mm, max {1e3 * m['max_error']:.1f} mm, "
                    f"step {1e6 * m['step_time_median']:.0f} us"
                )
            else:
                summary = f"{run.status}: {run.message}"
            progress(f"{scenario.name:13s} {spec.key:9s} {took:5.1f} s  {summary}")
        scenario_figure(
            scenario,
            [runs[(scenario.name, c.key)] for c in CONTROLLERS],
            figures / f"comparison_{scenario.name}.png",
        )
    summary_figure(chosen, runs, figures / "comparison_summary.png")
    wall = time.perf_counter() - began
    document = {
        "full": args.full,
        "wall_time": wall,
        "scenarios": [
            {"name": s.name, "title": s.title, "duration": s.duration, "note": s.note}
            for s in chosen
        ],
        "gains": {
            preset: None if src is None else {"origin": src.origin, "detail": src.detail}
            for preset, src in gains_used.items()
        },
        "runs": [run.to_dict() for run in runs.values()],
    }
    atomic_write_text(out / "comparison.json", json.dumps(document, indent=1) + "\n")
    page = markdown(chosen, runs, full=args.full, gains=gains_used, wall_time=wall)
    atomic_write_text(out / "comparison.md", page)
    progress(f"wrote {out / 'comparison.md'}, {out / 'comparison.json'} and {figures}")
    return 0


def main(argv=None) -> int:
    """``python studies/pid_vs_mpc.py [--full] [--out DIR] [--quiet]``; returns 0."""
    parser = argparse.ArgumentParser(
        prog="pid_vs_mpc",
        description="Compare the cascaded PID (default and tuned gains) with the linear and "
        "nonlinear MPC on the same plant, references and disturbances.",
    )
    add_arguments(parser)
    return run_study(parser.parse_args(argv))
