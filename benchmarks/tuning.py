"""PID tuning speed (issue 5): ``run(quick) -> dict`` and ``__main__``.

A full-cascade tuning of the Crazyflie (16 decision variables: P/I/D of every loop,
roll = pitch and north = east) with :class:`rotoropt.tuning.TuningOptions`' defaults (the default
scenarios at 500 Hz, ITAE, Ms <= 1.7, robust off, ipopt to convergence), timed with
``time.perf_counter`` around the whole :func:`rotoropt.tune_pid` call:

* cold cache: a fresh, empty ``ROTOROPT_CACHE_DIR``, so the closed-loop period with its
  cost terms and its reverse derivative are generated and compiled (gcc -O1; one library
  of 0.66 MB of C, the outer update and the inner tick each generated once; the scenarios
  are unrolled around it by an MX ``mapaccum``, and half of them flown in a forked
  process);
* warm cache: the same folder again, so the libraries are loaded without compiling.

setup - (cold) minus setup (warm) is the compile.

Also the time of one cost evaluation (all scenarios) and of one cost + gradient. The
evaluation rows need the tuning problem itself: ``rotoropt.tuning.tuning_problem`` and
``rotoropt.tuning.default_scenarios``.

    python benchmarks/tuning.py [--quick]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

if __package__ in (None, ""):  # run as a script: make ``benchmarks`` importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import rotoropt  # noqa: E402
from benchmarks.report import Figure, summary  # noqa: E402
from rotoropt.tuning import (
    default_scenarios,  # noqa: E402
    tuning_problem,  # noqa: E402
)

SECTION = "PID tuning"


def _tune(model, options) -> dict:
    start = time.perf_counter()
    result = rotoropt.tune_pid(model, options)
    wall = time.perf_counter() - start
    return {
        "wall": wall,
        "solve": result.solve_time,
        "setup": wall - result.solve_time,
        "iterations": result.iterations,
        "cost": result.cost,
        "initial_cost": result.initial_cost,
        "ms_max": max(m.ms for m in result.input_margins.values()),
        "status": result.status,
    }


def _options(quick: bool) -> rotoropt.tuning.TuningOptions:
    """Quick: 2 scenarios of 0.2 s, 2 iterations, SX VM (no compile); else the defaults."""
    if quick:
        return rotoropt.tuning.TuningOptions(
            duration=0.2,
            max_iter=2,
            scenarios=default_scenarios()[:2],
            ms_points=20,
            compiled=False,
        )
    return rotoropt.tuning.TuningOptions()


def run(quick: bool = False, repeats: int | None = None) -> dict:
    """Cold- and warm-cache tuning times: ``rows``, ``figures`` and ``markdown`` lines
    (``repeats`` cold/warm pairs: 3 by default, 1 when quick)."""
    model = rotoropt.Model(rotoropt.load_vehicle("crazyflie"))
    options = _options(quick)
    scenarios = options.scenarios or default_scenarios()
    repeats = repeats or (1 if quick else 3)
    old = os.environ.get("ROTOROPT_CACHE_DIR")
    cold, warm, evals, grads = [], [], [], []
    try:
        for _ in range(repeats):
            with tempfile.TemporaryDirectory() as folder:
                os.environ["ROTOROPT_CACHE_DIR"] = folder
                cold.append(_tune(model, options))
                warm.append(_tune(model, options))
                gains = rotoropt.default_gains(model, dt=options.dt)
                problem = tuning_problem(model, gains, options)
                theta = problem.theta_of(gains)
                objective = problem.simulation.objective
                for k in range(5):
                    g = problem.gains(theta * (1 + 1e-3 * k))
                    t = time.perf_counter()
                    objective.evaluate(g)
                    evals.append(time.perf_counter() - t)
                    t = time.perf_counter()
                    objective.gradient(g)
                    grads.append(time.perf_counter() - t)
                objective.close()  # the process flying the second half of the flights
    finally:
        if old is None:
            os.environ.pop("ROTOROPT_CACHE_DIR", None)
        else:
            os.environ["ROTOROPT_CACHE_DIR"] = old

    case = f"crazyflie, {len(scenarios)} scenarios x {options.duration:g} s"
    rows = []
    figures = []
    for label, runs in (("cold cache (compile)", cold), ("warm cache", warm)):
        stats = {k: summary([r[k] for r in runs]) for k in runs[0] if k != "status"}
        rows.append({"case": label, "status": sorted({r["status"] for r in runs}), **stats})
        figures.append(Figure(SECTION, case, f"tune_pid wall, {label}", "s", **stats["wall"]))
    evaluation = summary([t * 1e3 for t in evals])
    gradient = summary([t * 1e3 for t in grads])
    figures += [
        Figure(SECTION, case, "one cost evaluation", "ms", **evaluation),
        Figure(SECTION, case, "one cost + reverse-mode gradient", "ms", **gradient),
    ]
    lines = [
        f"Crazyflie, full cascade (16 variables), {len(scenarios)} scenarios x "
        f"{options.duration:g} s at 500 Hz "
        f"(Heun physics, motor dynamics), ITAE, Ms <= {options.ms_max:g}, at most "
        f"{options.max_iter} ipopt iterations (limited-memory Hessian, tol {options.tol:g}, "
        f"acceptable {options.acceptable_tol:g} with a relative cost change below "
        f"{options.acceptable_obj_change_tol:g} for {options.acceptable_iter} iterations). Wall "
        "time of the whole `tune_pid` call: median "
        f"(interquartile range) of {repeats} run(s); setup = wall - ipopt time (trim, "
        "linearisation, building, generating and compiling or loading the libraries, "
        "margins; cold minus warm is the compile). The flights are flown in two halves, the "
        "second in a forked process (2 cores). Target (issue 13): <= 20 s cold, <= 10 s "
        "warm."
        + (
            " **Quick run: 2 scenarios of 0.2 s, 2 iterations, SX VM (nothing compiled, so"
            " cold and warm are the same work), for checking only.**"
            if quick
            else ""
        ),
        "",
        "| case | wall (s) | setup (s) | ipopt (s) | iterations | ipopt status "
        "| cost (initial -> final) | max Ms at the plant input | runs |",
        "|---|---:|---:|---:|---:|---|---|---:|---:|",
    ]

    def cell(stats: dict) -> str:
        return f"{stats['median']:.1f} ({stats['q1']:.1f} - {stats['q3']:.1f})"

    for r in rows:
        lines.append(
            f"| {r['case']} | {cell(r['wall'])} | {cell(r['setup'])} | {cell(r['solve'])} | "
            f"{r['iterations']['median']:.0f} | {', '.join(r['status'])} | "
            f"{r['initial_cost']['median']:.4f} -> "
            f"{r['cost']['median']:.4f} | {r['ms_max']['median']:.3f} | {r['wall']['runs']} |"
        )
    lines += [
        "",
        f"One evaluation of the {len(scenarios)} scenarios: {evaluation['median']:.1f} ms "
        f"(IQR {evaluation['q1']:.1f} - {evaluation['q3']:.1f}); with the reverse-mode "
        f"gradient: {gradient['median']:.1f} ms (IQR {gradient['q1']:.1f} - "
        f"{gradient['q3']:.1f}), over {len(evals)} calls.",
    ]
    return {"rows": rows, "figures": figures, "markdown": lines}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny sizes, to check the code runs")
    parser.add_argument("--repeats", type=int, default=None, help="cold/warm pairs (3)")
    args = parser.parse_args(argv)
    print("\n".join(run(args.quick, args.repeats)["markdown"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
