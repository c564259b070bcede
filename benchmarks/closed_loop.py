"""Speed of rotoropt's PID closed loop (motor dynamics, 1 kHz physics), compiled and on the SX VM.

    python benchmarks/closed_loop.py [--quick]    # prints and writes the docs/benchmarks.md section

``run(quick) -> dict`` is gathered by ``benchmarks/run.py``. Targets (issue 4): >= 100,000
steps/s on the SX virtual machine, >= 700,000 compiled, >= 1,000,000 vehicle-steps/s for a
compiled batch of 1,000.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
TARGETS = {"vm": 1e5, "compiled": 7e5, "batch": 1e6}


def _timed(fn, repeats: int) -> list[float]:
    fn()  # warm up (builds, loads)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return times


def _stats(work: float, times: list[float]) -> dict:
    rates = sorted(work / t for t in times)
    q = statistics.quantiles(rates, n=4) if len(rates) > 1 else [rates[0]] * 3
    return {"median": statistics.median(rates), "q1": q[0], "q3": q[2], "runs": len(rates)}


def _kernel(loop, function, periods: int, model, gains):
    """The whole flight as one mapaccum call (what fly() does per chunk)."""
    from rotoropt._allocation import hover_rotor_speeds
    from rotoropt._fast_call import evaluate
    from rotoropt._fly import initial_controller_state, initial_state

    run = function.mapaccum("bench", periods, 3)
    row = np.zeros(11)
    x = initial_state(model, None, row, loop.motors)
    xc = initial_controller_state(loop, x, row, hover_rotor_speeds(model))
    ref = np.zeros((11, periods))
    ref[0] = 1.0  # a 1 m step north
    p = model.parameters.values
    args = (
        x,
        xc,
        np.zeros(2),
        ref,
        gains.vector(),
        p,
        p,
        np.zeros((3 * loop.steps, periods)),
        np.ones(model.n_rotors),
        np.zeros(12 * loop.inner_per_outer),
    )
    return lambda: evaluate(run, *args)


def _batch(loop, function, periods: int, count: int, model, gains):
    """A 1 m step for ``count`` flights with dispersed masses, run as ``fly_batch`` runs
    it: chunks of ``_batched`` (mapaccum over periods, mapped over flights, 2 threads)
    called through bound buffers, the states carried from chunk to chunk."""
    from rotoropt._allocation import hover_rotor_speeds
    from rotoropt._fast_call import BoundFunction
    from rotoropt._fly import initial_controller_state, initial_state
    from rotoropt._fly_batch import _CHUNK_COLUMNS, _batched

    chunk = max(1, min(periods, _CHUNK_COLUMNS // count))
    batch = BoundFunction(_batched(loop, function, chunk, count, 2))
    row = np.zeros(11)
    x = initial_state(model, None, row, loop.motors)
    xc = initial_controller_state(loop, x, row, hover_rotor_speeds(model))
    rng = np.random.default_rng(0)
    p = np.tile(model.parameters.values[:, None], (1, count))
    p[0] *= 1 + 0.1 * rng.uniform(-1, 1, count)  # mass dispersion, constant in time
    ref = np.zeros((11, count))
    ref[0] = 1.0  # a 1 m step

    def per_period(a):  # (rows, count) -> flight-major (rows, count * chunk)
        return np.repeat(a, chunk, axis=1)

    start = (np.tile(x[:, None], (1, count)), np.tile(xc[:, None], (1, count)))
    inputs = (
        per_period(ref),
        per_period(np.tile(gains.vector()[:, None], (1, count))),
        per_period(p),
        per_period(np.tile(model.parameters.values[:, None], (1, count))),
        np.zeros((3 * loop.steps, count * chunk)),
        np.ones((model.n_rotors, count * chunk)),
        np.zeros((12 * loop.inner_per_outer, count * chunk)),
    )

    def run():
        x_now, xc_now, tot_now = *start, np.zeros((2, count))
        for _ in range(periods // chunk):
            out = batch(x_now, xc_now, tot_now, *inputs)
            last = np.arange(count) * chunk + chunk - 1
            x_now, xc_now, tot_now = (out[k][:, last] for k in range(3))

    return run


def _fly_batch(model, count: int, seconds: float):
    """End to end: ``rotoropt.fly_batch`` over ``count`` mass-dispersed plants."""
    import rotoropt
    from rotoropt.references import step

    rng = np.random.default_rng(0)
    plants = np.tile(model.parameters.values, (count, 1))
    plants[:, 0] *= 1 + 0.1 * rng.uniform(-1, 1, count)
    return lambda: rotoropt.fly_batch(
        model, step((1.0, 0, 0)), parameters=plants, duration=seconds, compiled=True
    )


def run(quick: bool = False) -> dict:
    import rotoropt
    from rotoropt import _codegen
    from rotoropt._closed_loop import ClosedLoop
    from rotoropt._gains import default_gains

    load_start = os.getloadavg()[0]
    cache = tempfile.mkdtemp(prefix="rotoropt-bench-")
    os.environ["ROTOROPT_CACHE_DIR"] = cache  # measure compile time from a cold cache
    model = rotoropt.Model(rotoropt.load_vehicle("hummingbird"))
    gains = default_gains(model)
    repeats = 3 if quick else 7
    seconds = 2.0 if quick else 5.0
    count = 100 if quick else 1000
    results = {}
    integrators = ("heun",) if quick else ("heun", "rk3", "rk4")
    for name in integrators:
        loop = ClosedLoop(model, tableau=name, log=True)
        lean = ClosedLoop(model, tableau=name, log=False)
        periods = int(round(seconds / loop.period_time))
        steps = periods * loop.steps
        start = time.perf_counter()
        period = loop.period
        build = time.perf_counter() - start
        vm = _stats(steps, _timed(_kernel(loop, period, periods, model, gains), repeats))
        timings = {}
        compiled_fn = _codegen.compile_function(period, timings=timings)
        entry = {"instructions": period.n_instructions(), "build_s": build, "vm": vm}
        if compiled_fn is not None:
            entry["compile_s"] = timings["compile"]
            entry["compiled"] = _stats(
                steps, _timed(_kernel(loop, compiled_fn, periods, model, gains), repeats)
            )
            lean_timings = {}
            lean_fn = _codegen.compile_function(lean.period, timings=lean_timings)
            entry["compile_lean_s"] = lean_timings["compile"]
            b_periods = int(round(1.0 / lean.period_time))
            entry["batch"] = _stats(
                count * b_periods * lean.steps,
                _timed(_batch(lean, lean_fn, b_periods, count, model, gains), max(2, repeats // 2)),
            )
        results[name] = entry
    # End to end: fly() including sampling the reference and assembling the result.
    from rotoropt.references import step

    fly_times = {}
    for compiled in (False, True):
        f = lambda c=compiled: rotoropt.fly(model, step((1, 0, 0)), duration=seconds, compiled=c)  # noqa: E731
        fly_times[compiled] = _stats(seconds / 1e-3, _timed(f, repeats))
    results["fly"] = fly_times
    results["fly_batch"] = _stats(
        count * 1.0 / 1e-3, _timed(_fly_batch(model, count, 1.0), max(2, repeats // 2))
    )
    results["load"] = (load_start, os.getloadavg()[0])
    markdown = _markdown(results, quick, count, seconds)
    return {"markdown": markdown, "results": results}


def _fmt(stats: dict | None, target: float | None = None) -> str:
    if stats is None:
        return "n/a"
    text = f"{stats['median']:,.0f} ({stats['q1']:,.0f}-{stats['q3']:,.0f})"
    if target:
        text += f", {stats['median'] / target:.2f}x target"
    return text


def _markdown(results: dict, quick: bool, count: int, seconds: float) -> list[str]:
    lines = [
        "rotoropt's cascaded PID (100 Hz position/velocity, 500 Hz attitude/rate/allocation, "
        "speed loop and physics at 1 kHz), BLDC motor dynamics, hummingbird preset, a 1 m step; "
        f"{seconds:g} s flights; one `mapaccum` call over the one-period Function (compiled: "
        "C from CasADi codegen, gcc -O3 -march=native -ffp-contract=off, loaded with "
        "`casadi.external`), called through buffers bound to numpy arrays (`rotoropt._fast_call`; "
        "a plain CasADi call converts every number to and from `DM`, which had capped the "
        "batch at 0.55 M vehicle-steps/s). The batch runs as `fly_batch` runs it: each "
        "flight's time loop `mapaccum`'d, mapped over the flights with 2 threads, in chunks "
        "of at most 20,000 flight-periods, with a 10 % mass dispersion. "
        "Steps/s: median (interquartile range) over the repeats, and the "
        "ratio to the issue's target. The machine is shared by other jobs; figures vary "
        "by tens of percent between runs; load average (1 min) at the start and end of this run: "
        f"{results['load'][0]:.2f} / {results['load'][1]:.2f} (2 cores: above ~1, the figures "
        "measure the contention, not rotoropt).",
        "",
        "| physics step | SX instructions per 10 steps | SX VM steps/s | compiled steps/s | "
        f"compiled batch of {count} vehicle-steps/s | compile s (logged / lean) |",
        "|---|---|---|---|---|---|",
    ]
    for name in ("heun", "rk3", "rk4"):
        if name not in results:
            continue
        e = results[name]
        lines.append(
            f"| {name}{' (default)' if name == 'heun' else ''} | {e['instructions']:,} | "
            f"{_fmt(e['vm'], TARGETS['vm'])} | {_fmt(e.get('compiled'), TARGETS['compiled'])} | "
            f"{_fmt(e.get('batch'), TARGETS['batch'])} | "
            f"{e.get('compile_s', float('nan')):.1f} / "
            f"{e.get('compile_lean_s', float('nan')):.1f} |"
        )
    fly_times = results["fly"]
    lines += [
        "",
        f"End to end, `rotoropt.fly(..., duration={seconds:g})` with sampling and result assembly: "
        f"SX VM {_fmt(fly_times[False])} steps/s, compiled {_fmt(fly_times[True])} steps/s. "
        f"`rotoropt.fly_batch` of {count} mass-dispersed flights of 1 s, with sampling and "
        f"result assembly: {_fmt(results['fly_batch'], TARGETS['batch'])} vehicle-steps/s.",
        "",
        "Heun is the default physics step: at dt = 1 ms it differs from a 20-substep RK4 "
        "solution by < 3e-7 m in position over a 6 s circle (RK3: < 6e-9 m, RK4: < 5e-10 m), "
        "far below the effect of the controller's own discretisation (changing the speed-loop "
        'rate alone moves the path by ~1e-6 m); `integrator="rk4"` selects RK4.',
    ]
    if quick:
        lines.append("")
        lines.append(f"**Quick run** ({count} vehicles in the batch): for checking only.")
    return lines


def _write_section(lines: list[str], path: Path) -> None:
    """Replace (or add) the "## Closed loop" section of ``path`` up to the next heading."""
    text = path.read_text().splitlines() if path.exists() else ["# Benchmarks", ""]
    if "## Closed loop" in text:
        start = text.index("## Closed loop") + 1
        end = start
        while end < len(text) and not text[end].startswith(("## ", "### ")):
            end += 1
        text = text[:start] + ["", *lines, ""] + text[end:]
    else:
        text += ["## Closed loop", "", *lines, ""]
    path.write_text("\n".join(text) + "\n")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "benchmarks.md")
    args = parser.parse_args()
    sys.path.insert(0, str(ROOT))
    section = run(args.quick)["markdown"]
    print("\n".join(section))
    _write_section(section, args.out)
    print(f"wrote the closed-loop section of {args.out}")
