"""Speed of rotoropt's PID closed loop (motor dynamics, 1 kHz physics), compiled and on the SX VM.

    python benchmarks/closed_loop.py [--quick]    # prints the docs/benchmarks.md section

``run(quick) -> dict`` (``markdown`` lines, ``figures``) is gathered by
``benchmarks/run.py``. Targets (issue 4): >= 100,000 steps/s on the SX virtual machine,
>= 700,000 compiled, >= 1,000,000 vehicle-steps/s for a compiled batch of 1,000.

The kernel and batch rows call the closed loop's one-period Function directly, as
``fly`` and ``fly_batch`` do, which needs rotoropt's private names (``_closed_loop``,
``_fly``, ``_fly_batch``, ``_fast_call``, ``_codegen``); the end-to-end rows use the
public ``fly`` and ``fly_batch``.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

if __package__ in (None, ""):  # run as a script: make ``benchmarks`` importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.report import Figure, fmt, summary  # noqa: E402
from benchmarks.speed import QUICK_FLAGS  # noqa: E402

TARGETS = {"vm": 1e5, "compiled": 7e5, "batch": 1e6}
SECTION = "closed loop"


def _timed(fn, repeats: int) -> list[float]:
    fn()  # warm up (builds, loads)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return times


def _rates(work: float, times: list[float]) -> dict:
    return summary([work / t for t in times])


def _start(loop, model):
    """Plant and controller states hovering at the origin, as ``fly`` starts them."""
    import rotoropt
    from rotoropt.sim import initial_controller_state, initial_state

    row = np.zeros(11)
    x = initial_state(model, None, row, loop.motors)
    return x, initial_controller_state(loop, x, row, rotoropt.analysis.hover_rotor_speeds(model))


def _kernel(loop, function, periods: int, model, gains):
    """The whole flight as one mapaccum call (what fly() does per chunk)."""
    from rotoropt.codegen import evaluate

    run = function.mapaccum("bench", periods, 3)
    x, xc = _start(loop, model)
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
    it: chunks of ``batched_function`` (mapaccum over periods, mapped over flights, 2 threads),
    as long as ``fly_batch`` makes them, called through bound buffers, the states
    carried from chunk to chunk."""
    from rotoropt.codegen import BoundFunction
    from rotoropt.sim import CHUNK_COLUMNS, CHUNK_SECONDS, batched_function

    chunk = max(1, min(int(round(CHUNK_SECONDS / loop.period_time)), CHUNK_COLUMNS // count))
    x, xc = _start(loop, model)
    rng = np.random.default_rng(0)
    p = np.tile(model.parameters.values[:, None], (1, count))
    p[0] *= 1 + 0.1 * rng.uniform(-1, 1, count)  # mass dispersion, constant in time
    ref = np.zeros((11, count))
    ref[0] = 1.0  # a 1 m step
    calls = []  # (bound function, its inputs) per chunk, the last one possibly shorter
    for begin in range(0, periods, chunk):
        n_per = min(chunk, periods - begin)

        def per_period(a, n_per=n_per):  # (rows, count) -> flight-major (rows, count * n_per)
            return np.repeat(a, n_per, axis=1)

        inputs = (
            per_period(ref),
            per_period(np.tile(gains.vector()[:, None], (1, count))),
            per_period(p),
            per_period(np.tile(model.parameters.values[:, None], (1, count))),
            np.zeros((3 * loop.steps, count * n_per)),
            np.ones((model.n_rotors, count * n_per)),
            np.zeros((12 * loop.inner_per_outer, count * n_per)),
        )
        bound = BoundFunction(batched_function(loop, function, n_per, count, 2))
        calls.append((bound, inputs, np.arange(count) * n_per + n_per - 1))
    start = (np.tile(x[:, None], (1, count)), np.tile(xc[:, None], (1, count)))

    def run():
        x_now, xc_now, tot_now = *start, np.zeros((2, count))
        for bound, inputs, last in calls:
            out = bound(x_now, xc_now, tot_now, *inputs)
            x_now, xc_now, tot_now = (out[k][:, last] for k in range(3))

    return run


def _fly_batch(model, count: int, seconds: float, compiled: bool):
    """End to end: ``rotoropt.fly_batch`` over ``count`` mass-dispersed plants."""
    import rotoropt
    from rotoropt.references import step

    rng = np.random.default_rng(0)
    plants = np.tile(model.parameters.values, (count, 1))
    plants[:, 0] *= 1 + 0.1 * rng.uniform(-1, 1, count)
    return lambda: rotoropt.fly_batch(
        model, step((1.0, 0, 0)), parameters=plants, duration=seconds, compiled=compiled
    )


def _measure(quick: bool) -> dict:
    import rotoropt
    from rotoropt.codegen import DEFAULT_FLAGS, compile_function
    from rotoropt.references import step
    from rotoropt.sim import ClosedLoop

    flags = QUICK_FLAGS if quick else DEFAULT_FLAGS
    model = rotoropt.Model(rotoropt.load_vehicle("hummingbird"))
    gains = rotoropt.default_gains(model)
    repeats = 3 if quick else 7
    seconds = 0.2 if quick else 5.0
    batch_seconds = 0.2 if quick else 1.0
    count = 10 if quick else 1000
    results = {"seconds": seconds, "batch_seconds": batch_seconds, "count": count}
    for name in ("heun",) if quick else ("heun", "rk3", "rk4"):
        loop = ClosedLoop(model, integrator=name, log=True)
        lean = ClosedLoop(model, integrator=name, log=False)
        periods = int(round(seconds / loop.period_time))
        period = loop.period
        work = periods * loop.steps
        vm = _rates(work, _timed(_kernel(loop, period, periods, model, gains), repeats))
        timings, lean_timings = {}, {}
        compiled_fn = compile_function(period, flags=flags, timings=timings)
        lean_fn = compile_function(lean.period, flags=flags, timings=lean_timings)
        if compiled_fn is None or lean_fn is None:
            raise RuntimeError("no C compiler (gcc/cc or $CC): no compiled rows to measure")
        b_periods = int(round(batch_seconds / lean.period_time))
        results[name] = {
            "instructions": period.n_instructions(),
            "vm": vm,
            "compiled": _rates(
                work,
                _timed(_kernel(loop, compiled_fn, periods, model, gains), repeats),
            ),
            "batch": _rates(
                count * b_periods * lean.steps,
                _timed(_batch(lean, lean_fn, b_periods, count, model, gains), max(3, repeats // 2)),
            ),
            "compile_s": timings["compile"],
            "compile_lean_s": lean_timings["compile"],
        }
    # End to end, with sampling the reference and assembling the result. A quick run keeps
    # to the SX VM: fly's own compile (gcc -O3) would take most of its time.
    physics_steps = seconds / 1e-3
    results["fly"] = {
        c: _rates(
            physics_steps,
            _timed(
                lambda c=c: rotoropt.fly(model, step((1, 0, 0)), duration=seconds, compiled=c),
                repeats,
            ),
        )
        for c in ((False,) if quick else (False, True))
    }
    results["fly_batch"] = _rates(
        count * batch_seconds / 1e-3,
        _timed(_fly_batch(model, count, batch_seconds, not quick), max(3, repeats // 2)),
    )
    return results


def run(quick: bool = False) -> dict:
    """``{"markdown": lines, "figures": [Figure], "results": dict}``; compile times from a
    cold cache (a fresh ``ROTOROPT_CACHE_DIR``, restored afterwards)."""
    old = os.environ.get("ROTOROPT_CACHE_DIR")
    try:
        with tempfile.TemporaryDirectory(prefix="rotoropt-bench-") as cache:
            os.environ["ROTOROPT_CACHE_DIR"] = cache
            results = _measure(quick)
    finally:
        if old is None:
            os.environ.pop("ROTOROPT_CACHE_DIR", None)
        else:
            os.environ["ROTOROPT_CACHE_DIR"] = old
    return {
        "markdown": _markdown(results, quick),
        "figures": _figures(results),
        "results": results,
    }


def _figures(results: dict) -> list[Figure]:
    seconds, count = results["seconds"], results["count"]
    case = f"hummingbird PID, 1 m step, {seconds:g} s"
    batch_case = f"{count} x hummingbird PID, 1 m step, {results['batch_seconds']:g} s"
    out = []
    for name in ("heun", "rk3", "rk4"):
        if name not in results:
            continue
        e = results[name]
        for key, c, label, unit in (
            ("vm", case, "SX VM, one mapaccum call", "steps/s"),
            ("compiled", case, "compiled, one mapaccum call", "steps/s"),
            ("batch", batch_case, "compiled batch, as fly_batch runs it", "vehicle-steps/s"),
        ):
            out.append(Figure(SECTION, c, f"{label} ({name})", unit, **e[key]))
        for key, label in (("compile_s", "logged"), ("compile_lean_s", "lean")):
            t = e[key]
            out.append(Figure(SECTION, case, f"gcc compile, {label} ({name})", "s", t, t, t, 1))
    for compiled, s in results["fly"].items():
        label = "rotoropt.fly, " + ("compiled" if compiled else "SX VM")
        out.append(Figure(SECTION, case, label, "steps/s", **s))
    out.append(
        Figure(
            SECTION,
            batch_case,
            "rotoropt.fly_batch, " + ("compiled" if len(results["fly"]) > 1 else "SX VM"),
            "vehicle-steps/s",
            **results["fly_batch"],
        )
    )
    return out


def _cell(stats: dict | None, target: float | None = None) -> str:
    if stats is None:
        return "n/a"
    text = f"{fmt(stats['median'])} ({fmt(stats['q1'])} - {fmt(stats['q3'])})"
    if target:
        text += f", {stats['median'] / target:.2f}x target"
    return text


def _markdown(results: dict, quick: bool) -> list[str]:
    seconds, count = results["seconds"], results["count"]
    lines = [
        "rotoropt's cascaded PID (100 Hz position/velocity, 500 Hz attitude/rate/allocation, "
        "speed loop and physics at 1 kHz), BLDC motor dynamics, hummingbird preset, a 1 m step; "
        f"{seconds:g} s flights; one `mapaccum` call over the one-period Function (compiled: "
        "C from CasADi codegen, gcc "
        + " ".join(QUICK_FLAGS[:1] if quick else ("-O3", "-march=native", "-ffp-contract=off"))
        + ", loaded with `casadi.external`), called through buffers bound to numpy arrays "
        "(`rotoropt.codegen`; a plain CasADi call converts every number to and from `DM`). "
        "The batch runs as `fly_batch` runs it: each flight's time loop `mapaccum`'d, mapped "
        "over the flights with 2 threads, in `fly_batch`'s chunks, with a 10 % mass dispersion, "
        f"{results['batch_seconds']:g} s flights. Steps/s: median (interquartile range) over the "
        "repeats, and the ratio to the issue's target. Compile times: one compile each, from "
        "an empty cache.",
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
            f"{_cell(e['vm'], TARGETS['vm'])} | {_cell(e['compiled'], TARGETS['compiled'])} | "
            f"{_cell(e['batch'], TARGETS['batch'])} | "
            f"{e['compile_s']:.1f} / {e['compile_lean_s']:.1f} |"
        )
    fly_times = results["fly"]
    compiled_fly = f", compiled {_cell(fly_times[True])} steps/s" if True in fly_times else ""
    lines += [
        "",
        f"End to end, `rotoropt.fly(..., duration={seconds:g})` with sampling and result assembly: "
        f"SX VM {_cell(fly_times[False])} steps/s{compiled_fly}. "
        f"`rotoropt.fly_batch` of {count} mass-dispersed flights of "
        f"{results['batch_seconds']:g} s"
        + (", on the SX VM" if quick else ", compiled")
        + f", with sampling and result assembly: {_cell(results['fly_batch'], TARGETS['batch'])}"
        " vehicle-steps/s.",
        "",
        "Heun is the default physics step: at dt = 1 ms it differs from a 20-substep RK4 "
        "solution by < 3e-7 m in position over a 6 s circle (RK3: < 6e-9 m, RK4: < 5e-10 m), "
        "far below the effect of the controller's own discretisation (changing the speed-loop "
        'rate alone moves the path by ~1e-6 m); `integrator="rk4"` selects RK4.',
    ]
    if quick:
        lines += [
            "",
            f"**Quick run** (heun only, {count} vehicles, gcc -O0, `fly` and `fly_batch` on "
            "the SX VM): for checking that the code runs, not for its figures.",
        ]
    return lines


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny sizes, to check the code runs")
    args = parser.parse_args()
    print("\n".join(run(args.quick)["markdown"]))
