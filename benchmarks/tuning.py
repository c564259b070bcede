"""PID tuning speed (issue 5): ``run(quick) -> dict`` and ``__main__``.

A full-cascade tuning of the Crazyflie (16 decision variables: P/I/D of every loop,
roll = pitch and north = east), the default scenarios of 5 s at 500 Hz, ITAE, Ms <= 1.7, robust
off, 40 ipopt iterations at most, timed with ``time.perf_counter`` around the whole
:func:`rotoropt.tune_pid` call:

* cold cache: a fresh, empty ``ROTOROPT_CACHE_DIR``, so the scenario cost and its gradient
  are generated and compiled (gcc -O1);
* warm cache: the same folder again, so the libraries are loaded without compiling.

Also the median time of one cost evaluation (all scenarios) and of one cost + gradient.

    python benchmarks/tuning.py [--quick]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import rotoropt  # noqa: E402
from rotoropt._tuning import tuning_problem  # noqa: E402
from rotoropt._tuning_scenarios import default_scenarios  # noqa: E402


def _tune(model, duration: float, max_iter: int) -> dict:
    start = time.perf_counter()
    result = rotoropt.tune_pid(model, duration=duration, max_iter=max_iter)
    wall = time.perf_counter() - start
    return {
        "wall": wall,
        "solve": result.solve_time,
        "setup": wall - result.solve_time,
        "iterations": result.iterations,
        "cost": result.cost,
        "initial_cost": result.initial_cost,
        "ms_max": max(m.ms for m in result.margins.values()),
    }


def run(quick: bool = False) -> dict:
    """Cold- and warm-cache tuning times; ``rows`` and a ``markdown`` section."""
    model = rotoropt.Model(rotoropt.load_vehicle("crazyflie"))
    duration, max_iter = (1.0, 5) if quick else (5.0, 40)
    repeats = 1 if quick else 3
    old = os.environ.get("ROTOROPT_CACHE_DIR")
    cold, warm = [], []
    try:
        for _ in range(repeats):
            with tempfile.TemporaryDirectory() as folder:
                os.environ["ROTOROPT_CACHE_DIR"] = folder
                cold.append(_tune(model, duration, max_iter))
                warm.append(_tune(model, duration, max_iter))
                gains = rotoropt.default_gains(model, dt=2e-3)
                problem = tuning_problem(model, gains, duration=duration, compile=True)
                theta = problem.theta_of(gains)
                objective = problem.simulation.objective
                evals, grads = [], []
                for k in range(5):
                    g = problem.gains(theta * (1 + 1e-3 * k))
                    t = time.perf_counter()
                    objective.evaluate(g)
                    evals.append(time.perf_counter() - t)
                    t = time.perf_counter()
                    objective.gradient(g)
                    grads.append(time.perf_counter() - t)
    finally:
        if old is None:
            os.environ.pop("ROTOROPT_CACHE_DIR", None)
        else:
            os.environ["ROTOROPT_CACHE_DIR"] = old

    def med(rows, key):
        return statistics.median(r[key] for r in rows)

    rows = [
        {"case": "cold cache (compile)", **{k: med(cold, k) for k in cold[0]}, "runs": len(cold)},
        {"case": "warm cache", **{k: med(warm, k) for k in warm[0]}, "runs": len(warm)},
    ]
    lines = [
        f"Crazyflie, full cascade (16 variables), {len(default_scenarios())} scenarios x "
        f"{duration:g} s at 500 Hz "
        f"(Heun physics, motor dynamics), ITAE, Ms <= 1.7, at most {max_iter} ipopt "
        "iterations (limited-memory Hessian). Wall time of the whole `tune_pid` call, median "
        "of the runs; setup = wall - ipopt time (trim, linearisation, building, generating "
        "and compiling or loading the libraries, margins). Target: < 60 s."
        + (" **Quick run: 1 s scenarios, 5 iterations.**" if quick else ""),
        "",
        "| case | wall (s) | setup (s) | ipopt (s) | iterations | cost (initial -> final) |"
        " max Ms (python-control) | runs |",
        "|---|---:|---:|---:|---:|---|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['case']} | {r['wall']:.1f} | {r['setup']:.1f} | {r['solve']:.1f} | "
            f"{r['iterations']:.0f} | {r['initial_cost']:.4f} -> {r['cost']:.4f} | "
            f"{r['ms_max']:.3f} | {r['runs']} |"
        )
    lines += [
        "",
        f"One evaluation of the {len(default_scenarios())} scenarios: "
        f"{statistics.median(evals) * 1e3:.1f} ms; with "
        f"the reverse-mode gradient: {statistics.median(grads) * 1e3:.1f} ms (median of 5).",
    ]
    return {
        "rows": rows,
        "evaluation_s": statistics.median(evals),
        "gradient_s": statistics.median(grads),
        "markdown": "\n".join(lines),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="1 s scenarios, 5 iterations")
    args = parser.parse_args(argv)
    print(run(args.quick)["markdown"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
