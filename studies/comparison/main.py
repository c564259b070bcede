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
_SAMPLES = {True: 16, False: 2}
"""Monte-Carlo samples: --full flies 8 scenarios x 4 controllers x 2 turbulence levels x 16
(about 7 min on 2 idle cores, 25 min on the shared machine the published page came from;
50 samples took 85 min there, docs/sweeps.md). Sixteen samples give the median well; their
5-95 % band lies between the smallest two and the largest two values, so it is coarse.
``--samples`` sets more. The short setting flies 2 on the circle."""
_SHORT_MC = {"scenarios": ("circle",), "duration": 1.5}
"""The short setting's Monte-Carlo: the acceptance circle, flights cut to 1.5 s."""


def _scheduler(args: argparse.Namespace):
    """The sweep's ``scheduler`` argument from ``--scheduler`` (see :func:`add_arguments`)."""
    choice = args.scheduler
    if choice is None:
        if not args.full:
            return None
        try:
            import distributed  # noqa: F401
        except ImportError:
            return None
        return "dask"
    return None if choice == "inprocess" else choice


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
    parser.add_argument(
        "--samples",
        type=int,
        default=None,
        help=f"Monte-Carlo samples per scenario, controller and turbulence level (default "
        f"{_SAMPLES[True]} with --full, else {_SAMPLES[False]} on the circle only)",
    )
    parser.add_argument(
        "--scheduler",
        default=None,
        help="Monte-Carlo backend: 'inprocess', 'dask' (a LocalCluster) or a Dask scheduler "
        "address (default: dask with --full when installed, else inprocess)",
    )
    parser.add_argument(
        "--workers", type=int, default=None, help="LocalCluster workers (default: the cores)"
    )
    parser.add_argument("--seed", type=int, default=0, help="Monte-Carlo seed (default 0)")


def run_study(args: argparse.Namespace) -> int:
    """Run the study for parsed ``args`` (see :func:`add_arguments`); returns 0."""
    # Imported here so that `rotoropt --help` (which registers these options) stays fast.
    from .controllers import CONTROLLERS, GainsSource, TunedGains
    from .monte_carlo import monte_carlo
    from .report import markdown, scenario_figure, summary_figure
    from .report_mc import mc_figure, mc_json, mc_markdown
    from .runs import fly_one
    from .scenarios import scenarios

    samples = _SAMPLES[args.full] if args.samples is None else args.samples
    if samples < 1:
        raise ValueError(f"--samples {samples}: need at least 1")
    scheduler = _scheduler(args)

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
    runs, sources_mc = {}, {}
    for scenario in chosen:
        model = rotoropt.Model(scenario.vehicle)
        preset = scenario.preset
        if preset not in gains_used:
            gains_used[preset] = tuned.get(scenario.vehicle, preset)
        sources = {
            "pid": GainsSource(rotoropt.default_gains(model), "default", "rotoropt.default_gains"),
            "pid_tuned": gains_used[preset],
        }
        for key, source in sources.items():
            sources_mc[(scenario.name, key)] = source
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

    mc_chosen = chosen if args.full or args.only else [
        s for s in chosen if s.name in _SHORT_MC["scenarios"]
    ]  # fmt: skip
    backend = {None: "in-process", "dask": "Dask LocalCluster"}.get(scheduler, f"Dask {scheduler}")
    progress(
        f"Monte-Carlo: {len(mc_chosen)} scenarios x controllers x 2 turbulence levels x "
        f"{samples} samples, {backend}"
    )
    mc_began = time.perf_counter()
    dataset, keys, stats = monte_carlo(
        mc_chosen,
        sources_mc,
        samples=samples,
        seed=args.seed,
        scheduler=scheduler,
        workers=args.workers,
        duration_cap=None if args.full else _SHORT_MC["duration"],
        progress=args.full and not args.quiet,
    )
    mc_wall = time.perf_counter() - mc_began
    for c, (name, key, level) in enumerate(keys):
        e = stats[c]
        rmse = "-" if e["rmse"] is None else f"{1e3 * e['rmse']['median']:.2f} mm"
        progress(f"{name:13s} {key:9s} {level:8s} median RMSE {rmse}, failed {e['failures']}")
    for scenario in mc_chosen:
        mc_figure(scenario, dataset, keys, figures / f"comparison_mc_{scenario.name}.png")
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
        "monte_carlo": mc_json(dataset, keys, stats, wall_time=mc_wall, backend=backend),
    }
    atomic_write_text(out / "comparison.json", json.dumps(document, indent=1) + "\n")
    page = markdown(chosen, runs, full=args.full, gains=gains_used, wall_time=wall)
    page += "\n" + "\n".join(
        mc_markdown(mc_chosen, dataset, keys, stats, wall_time=mc_wall, backend=backend)
    )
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
