"""MPC solve times in closed loop (issue #11, point 6): ``run(quick, peers) -> dict``.

Each controller flies the Crazyflie circle (radius 1 m, 0.2 Hz) through
:func:`rotoropt.fly` (motor dynamics and speed loop in the plant) at 50 Hz with
N = 20. Every control step is timed with ``time.perf_counter`` around the whole
controller call (reference preview, disturbance estimate, QP vectors, solve,
bookkeeping), so Python overhead is included; the figures are the median and
interquartile range over the flight's steps, and their 99th percentile.

The linear MPC's baselines fly the same flight in the same run
(:mod:`benchmarks.mpc_baselines`): OSQP on the sparse (non-condensed) formulation of
the same QP, and TinyMPC's Python package (optional, the bench extra) on the problem
without soft and voltage rows. The goals of issue #11 are checked as ratios of medians
measured here, so that the machine's speed cancels. A second table flies the fast
circle (31 deg of tilt) with the hover and the plan linearisation.

    python benchmarks/mpc.py [--quick] [--no-peers]
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import os
import sys
import time
from pathlib import Path

import numpy as np

if __package__ in (None, ""):  # run as a script: make ``benchmarks`` importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import rotoropt  # noqa: E402
from benchmarks.mpc_baselines import SparseOsqpMpc, TinyMpcMpc  # noqa: E402
from benchmarks.report import Figure, cpu_model, load_average, summary  # noqa: E402

SECTION = "MPC"
LMPC = "linear MPC, 12 + 4 states (default)"
SPARSE = "sparse-OSQP baseline, 12 + 4 states (same QP, not condensed)"
TINY = "TinyMPC baseline, 12 + 4 states (input box only)"
# Issue #11's goals, as ratios of medians measured in the same run.
GOAL_SPARSE, GOAL_TINY, GOAL_P99 = 0.1, 1.5, 3.0
NMPC = "nonlinear MPC RTI, 12 + 4 states (default)"
# The NMPC's goal is absolute, on the machine where docs/benchmarks.md ran 1.0 ms.
GOAL_NMPC_MS = 0.4


@contextlib.contextmanager
def _c_stdout_to_null():
    """TinyMPC prints a line per solve from C++ to the process's stdout (fd 1)."""
    sys.stdout.flush()
    saved = os.dup(1)
    with open(os.devnull, "w") as null:
        os.dup2(null.fileno(), 1)
        try:
            yield
        finally:
            os.dup2(saved, 1)
            os.close(saved)


class _Timed:
    """A controller wrapper that times every call: wall time (``perf_counter``) and the
    thread's CPU time (``thread_time``). On a loaded machine the wall time's tail is the
    scheduler's (a preempted step waits one time slice, about 4 ms); the CPU time counts
    only the work the step did, so its tail shows the algorithm's own outliers."""

    def __init__(self, controller) -> None:
        self._controller = controller
        self.rate = controller.rate
        self.wall: list[float] = []
        self.cpu: list[float] = []

    def __getattr__(self, name):  # set_reference, reset, internals: the wrapped one's
        return getattr(self._controller, name)

    def __call__(self, t, measured, reference):
        wall, cpu = time.perf_counter(), time.thread_time()
        command = self._controller(t, measured, reference)
        self.cpu.append(time.thread_time() - cpu)
        self.wall.append(time.perf_counter() - wall)
        return command


def _tinympc_missing(peers) -> str | None:
    """Why the TinyMPC row is not run, or ``None``."""
    installed = importlib.util.find_spec("tinympc") is not None
    if peers is not None and "tinympc" not in peers:
        return "--no-peers" if installed else "tinympc not installed (pip install -e '.[bench]')"
    return None if installed else "tinympc not installed (pip install -e '.[bench]')"


def _controllers(model, reference, compiled: bool | None):
    """``(label, make, motors)``. The lag-off MPCs assume ideal actuators, so they fly an
    ideal-actuator plant (motors off): with motor dynamics and rotor inertia the spin-up
    reaction they do not model takes the Crazyflie's yaw away (diverged at 6.3 s)."""
    lag_off = rotoropt.MpcConfig(actuator_lag=False)
    kw = {"reference": reference, "compiled": compiled}
    lmpc = rotoropt.LinearMpc
    yield (
        "linear MPC, 12 states (lag off, ideal actuators)",
        lambda: lmpc(model, config=lag_off, **kw),
        False,
    )
    yield LMPC, lambda: lmpc(model, **kw), True
    yield (
        "linear MPC, 12 + 4 states, OSQP every step (solver='osqp')",
        lambda: lmpc(model, solver="osqp", **kw),
        True,
    )
    yield (
        "linear MPC, 12 + 4 states, LTV (linearisation='plan')",
        lambda: lmpc(model, linearisation="plan", **kw),
        True,
    )
    yield SPARSE, lambda: SparseOsqpMpc(model, **kw), True
    yield TINY, lambda: TinyMpcMpc(model, **kw), True
    nmpc = rotoropt.NonlinearMpc
    yield (
        "nonlinear MPC RTI, 12 states (lag off, ideal actuators)",
        lambda: nmpc(model, config=lag_off, compiled=compiled),
        False,
    )
    yield NMPC, lambda: nmpc(model, compiled=compiled), True
    # The RTI's baseline in the same run: the RTI before the Riccati answer and the
    # closed-form inflow (the plant's 8 Newton steps in the prediction model, OSQP always).
    yield (
        "nonlinear MPC RTI, 12 + 4 states, previous path (8 inflow steps, OSQP every step)",
        lambda: nmpc(model, compiled=compiled, inflow_steps=8, riccati=False),
        True,
    )


def _fly(model, reference, make, motors, duration, compiled, quiet=False):
    start = time.perf_counter()
    controller = _Timed(make())
    built = time.perf_counter() - start
    with _c_stdout_to_null() if quiet else contextlib.nullcontext():
        result = rotoropt.fly(
            model,
            reference,
            controller=controller,
            duration=duration,
            compiled=compiled,
            motors=motors,
        )
    return controller, result, built


def _rmse_after(result, after: float) -> float:
    keep = result.time >= after
    error = result.state[keep, 0:3] - result.reference[keep, 0:3]
    return float(np.sqrt(np.mean(np.sum(error**2, axis=1))))


def run(quick: bool = False, peers=None) -> dict:
    """Closed-loop solve times: ``rows``, ``figures`` and ``markdown`` lines.

    ``peers``: the harness's imported optional packages (``None``: whatever imports).
    A quick run flies 0.4 s on the SX virtual machine (no C compile), to check the code.
    """
    model = rotoropt.Model(rotoropt.load_vehicle("crazyflie"))
    reference = rotoropt.references.circle(1.0, 5.0, center=(0.0, 0.0, -1.0))
    duration = 0.4 if quick else 20.0
    compiled = False if quick else None
    case = f"crazyflie circle, {duration:g} s, 50 Hz, N = 20"
    load_before = load_average()[0]
    rows, figures, skipped = [], [], []
    for label, make, motors in _controllers(model, reference, compiled):
        if label == TINY and (why := _tinympc_missing(peers)):
            skipped.append(f"{TINY}: not run ({why}).")
            continue
        controller, result, built = _fly(
            model, reference, make, motors, duration, compiled, quiet=label == TINY
        )
        stats = controller.statistics()
        times, cpu = np.asarray(controller.wall) * 1e3, np.asarray(controller.cpu) * 1e3
        step = summary(times)
        rows.append(
            {
                "controller": label,
                "steps": len(times),
                **{f"{k}_ms": step[k] for k in ("median", "q1", "q3")},
                "p99_ms": float(np.percentile(times, 99)),
                "cpu_median_ms": float(np.median(cpu)),
                "cpu_p99_ms": float(np.percentile(cpu, 99)),
                "iterations": stats.iterations_median,
                "failures": stats.failures,
                "capped": stats.iteration_limited,
                "rmse_mm": result.metrics().rmse * 1e3,
                "build_s": built,
            }
        )
        figures += [
            Figure(SECTION, case, f"{label}, time per control step", "ms", **step),
            Figure(SECTION, case, f"{label}, build", "s", built, built, built, 1),
        ]
    by = {r["controller"]: r for r in rows}
    lines = [
        f"CPU: {cpu_model()}; 1-min load {load_before:.2f} before, {load_average()[0]:.2f} "
        "after. Crazyflie circle (r = 1 m, 0.2 Hz) through `rotoropt.fly` with motor dynamics "
        "(the lag-off rows: ideal actuators, as their model assumes), "
        f"{duration:g} s, 50 Hz, N = 20, 4 inputs; each control step timed around the whole "
        "controller call, Python included: median, interquartile range and 99th percentile "
        "over the flight's steps, and the same for the thread's CPU time (`CPU`: without the "
        "time the step waited for a core). The baselines are `LinearMpc` with only the QP route "
        "replaced (benchmarks/mpc_baselines.py): the same references, estimate and "
        "bookkeeping.",
        "",
        "| controller | steps | median (ms) | IQR (ms) | p99 (ms) | p99 / median "
        "| CPU median (ms) | CPU p99 / median "
        "| QP iterations (median) | failures | capped | RMSE (mm) | build (s) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['controller']} | {r['steps']} | {r['median_ms']:.3f} | "
            f"{r['q1_ms']:.3f} - {r['q3_ms']:.3f} | {r['p99_ms']:.3f} | "
            f"{r['p99_ms'] / r['median_ms']:.1f} | {r['cpu_median_ms']:.3f} | "
            f"{r['cpu_p99_ms'] / r['cpu_median_ms']:.1f} | {r['iterations']:g} | {r['failures']} | "
            f"{r['capped']} | {r['rmse_mm']:.2f} | {r['build_s']:.1f} |"
        )
    lines += ["", *skipped] if skipped else []
    rti = by.get(NMPC)
    previous = [r for r in rows if "previous path" in r["controller"]]
    if rti and previous:
        lines += [
            "",
            f"NMPC RTI (default) against the previous path in this run: median "
            f"{rti['median_ms'] / previous[0]['median_ms']:.3f} x, p99 "
            f"{rti['p99_ms'] / previous[0]['p99_ms']:.3f} x; p99 / median "
            f"{rti['p99_ms'] / rti['median_ms']:.2f}. The RTI's QP iterations 0: "
            "the step took the exact Riccati answer (no inequality row active), OSQP otherwise.",
        ]
    nmpc_goals = _nmpc_goal_lines(by, previous)
    goals = _goal_lines(by) or (["| goal (issue #11) | measured | met |", "|---|---:|---|"]
                                if nmpc_goals else [])  # fmt: skip
    lines += ["", *goals, *nmpc_goals]
    lines += ["", *_fast_circle(model, quick, compiled, figures)]
    lines += ["", *_rotor_failure(quick, compiled, figures)]
    lines += [
        "",
        "`QP iterations` 0: the unconstrained answer met every row, so it is the QP's exact "
        "answer and OSQP was not called (see docs/mpc.md). `capped`: steps stopped by the "
        "QP's iteration budget (the MPCs have no wall-clock cap unless `MpcConfig.real_time` "
        "asks for one). `build`: one construction, including compiling Functions to C "
        "(cached on disk afterwards). TinyMPC: default rho 1, termination checked every 5 "
        "iterations (its default, every iteration, stops at the first with a zero plan), "
        "tolerance 1e-3 as the others; its terminal weight is its own Riccati solution and "
        "its prediction has no disturbance term."
        + (
            " **Quick run: 0.4 s flights on the SX virtual machine, for checking only.**"
            if quick
            else ""
        ),
    ]
    return {"rows": rows, "figures": figures, "markdown": lines}


def _goal_lines(by: dict) -> list[str]:
    """Issue #11's goals for the default linear MPC, as ratios of this run's medians."""
    lmpc = by.get(LMPC)
    if lmpc is None:
        return []
    out = ["| goal (issue #11) | measured | met |", "|---|---:|---|"]

    def add(text, value, goal):
        out.append(f"| {text} | {value:.3f} | {'yes' if value <= goal else 'no'} |")

    if SPARSE in by:
        add(
            f"LMPC median / sparse-OSQP median <= {GOAL_SPARSE:g}",
            lmpc["median_ms"] / by[SPARSE]["median_ms"],
            GOAL_SPARSE,
        )
    if TINY in by:
        add(
            f"LMPC median / TinyMPC median <= {GOAL_TINY:g}",
            lmpc["median_ms"] / by[TINY]["median_ms"],
            GOAL_TINY,
        )
    add(
        f"LMPC p99 / median <= {GOAL_P99:g} (wall time, with this run's load)",
        lmpc["p99_ms"] / lmpc["median_ms"],
        GOAL_P99,
    )
    add(
        f"LMPC p99 / median <= {GOAL_P99:g} (the step's CPU time)",
        lmpc["cpu_p99_ms"] / lmpc["cpu_median_ms"],
        GOAL_P99,
    )
    osqp = by.get("linear MPC, 12 + 4 states, OSQP every step (solver='osqp')")
    if osqp is not None:
        add(
            "LMPC RMSE / RMSE with OSQP every step <= 1 (no tracking loss)",
            lmpc["rmse_mm"] / osqp["rmse_mm"],
            1.0,
        )
    return out


def _nmpc_goal_lines(by: dict, previous: list) -> list[str]:
    """Issue #11's goals for the default NMPC RTI (rows of the LMPC's goal table)."""
    rti = by.get(NMPC)
    if rti is None:
        return []

    def row(text, value, goal):
        return f"| {text} | {value:.3f} | {'yes' if value <= goal else 'no'} |"

    out = [
        row(
            f"NMPC RTI median <= {GOAL_NMPC_MS:g} ms (absolute: on the quiet machine only)",
            rti["median_ms"],
            GOAL_NMPC_MS,
        ),
        row(
            f"NMPC RTI p99 / median <= {GOAL_P99:g} (the step's CPU time)",
            rti["cpu_p99_ms"] / rti["cpu_median_ms"],
            GOAL_P99,
        ),
    ]
    if previous:
        out.append(
            row(
                "NMPC RTI RMSE / the previous path's RMSE <= 1 (no tracking loss)",
                rti["rmse_mm"] / previous[0]["rmse_mm"],
                1.0,
            )
        )
    return out


def _fast_circle(model, quick: bool, compiled, figures: list) -> list[str]:
    """The fast circle (r = 1 m in 2.6 s, 31 deg of tilt) with both linearisations."""
    period = 2.6
    reference = rotoropt.references.circle(1.0, period, center=(0.0, 0.0, -1.0))
    duration = 0.4 if quick else 4 * period
    out = [
        f"Fast circle (r = 1 m in {period:g} s, 31 deg of tilt, the comparison study's case), "
        f"{duration:g} s: RMSE after the first lap (the whole flight in a quick run).",
        "",
        "| linear MPC, 12 + 4 states | RMSE (mm) | median step (ms) | p99 (ms) | failures |",
        "|---|---:|---:|---:|---:|",
    ]
    case = f"crazyflie fast circle, {duration:g} s, 50 Hz, N = 20"
    for mode in ("hover", "plan"):
        make = lambda mode=mode: rotoropt.LinearMpc(  # noqa: E731
            model, reference=reference, compiled=compiled, linearisation=mode
        )
        controller, result, _ = _fly(model, reference, make, True, duration, compiled)
        times = np.asarray(controller.wall) * 1e3
        rmse = _rmse_after(result, 0.0 if quick else period) * 1e3
        step = summary(times)
        figures.append(Figure(SECTION, case, f"LTV {mode}, time per control step", "ms", **step))
        out.append(
            f"| linearisation={mode!r} | {rmse:.2f} | {step['median']:.3f} | "
            f"{np.percentile(times, 99):.3f} | {controller.statistics().failures} |"
        )
    return out


def _rotor_failure(quick: bool, compiled, figures: list) -> list[str]:
    """The comparison study's rotor failure (hexacopter hold, rotor 1 fails at 1 s): the
    NMPC's steps after the fault, with the Riccati route (pinned inputs eliminated) and
    with OSQP on every step, in the same run."""
    model = rotoropt.Model(rotoropt.load_vehicle("hexacopter"))
    reference = rotoropt.references.hold((0.0, 0.0, -1.0))
    fault_at, duration = (0.2, 0.4) if quick else (1.0, 6.0)
    faults = rotoropt.Disturbances(faults=(rotoropt.disturbances.RotorFault(0, at=fault_at),))
    out = [
        f"Rotor failure (hexacopter hold, rotor 1 fails at {fault_at:g} s, the comparison "
        f"study's case), {duration:g} s: the NMPC's control steps after the fault.",
        "",
        "| nonlinear MPC RTI, 12 + 6 states | median step after the fault (ms) | p99 (ms) "
        "| QP iterations (median, whole flight) | RMSE (mm) |",
        "|---|---:|---:|---:|---:|",
    ]
    case = f"hexacopter rotor failure, {duration:g} s, 50 Hz, N = 20"
    for label, riccati in (("Riccati route (default)", True), ("OSQP every step", False)):
        controller = _Timed(
            rotoropt.NonlinearMpc(model, reference=reference, compiled=compiled, riccati=riccati)
        )
        result = rotoropt.fly(
            model, reference, controller=controller, duration=duration, compiled=compiled,
            disturbances=faults,
        )  # fmt: skip
        times = np.asarray(controller.wall[round(fault_at * controller.rate) :]) * 1e3
        step = summary(times)
        figures.append(Figure(SECTION, case, f"NMPC {label}, time per step after the fault",
                              "ms", **step))  # fmt: skip
        out.append(
            f"| {label} | {step['median']:.3f} | {np.percentile(times, 99):.3f} | "
            f"{controller.statistics().iterations_median:g} | "
            f"{result.metrics().rmse * 1e3:.2f} |"
        )
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="0.4 s flights, SX VM")
    parser.add_argument("--no-peers", action="store_true", help="leave out TinyMPC")
    args = parser.parse_args(argv)
    print("\n".join(run(args.quick, frozenset() if args.no_peers else None)["markdown"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
