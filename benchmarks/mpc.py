"""MPC solve times in closed loop (issue 6): ``run(quick) -> dict`` and ``__main__``.

Each controller flies the Crazyflie circle (radius 1 m, 0.2 Hz) through
:func:`rotoropt.fly` (motor dynamics and speed loop in the plant) at 50 Hz with
N = 20. Every control step is timed with ``time.perf_counter`` around the whole
controller call (reference preview, disturbance estimate, QP vectors, solve,
bookkeeping), so Python overhead is included; the figures are the median and
interquartile range over the flight's steps, and their 99th percentile.

    python benchmarks/mpc.py [--quick]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

if __package__ in (None, ""):  # run as a script: make ``benchmarks`` importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import rotoropt  # noqa: E402
from benchmarks.report import Figure, summary  # noqa: E402

_TARGETS = {"lmpc": (0.3e-3, 1e-3), "nmpc-rti": (0.4e-3, None), "nmpc-rti-previous": (None, None)}
SECTION = "MPC"


class _Timed:
    """A :class:`rotoropt.sim.Controller` that times every call of the controller it wraps."""

    def __init__(self, controller) -> None:
        self._controller = controller
        self.rate = controller.rate
        self.times: list[float] = []

    def __getattr__(self, name):  # set_reference, reset, internals: the wrapped one's
        return getattr(self._controller, name)

    def __call__(self, t, measured, reference):
        start = time.perf_counter()
        command = self._controller(t, measured, reference)
        self.times.append(time.perf_counter() - start)
        return command


def _controllers(model, compiled: bool | None):
    # The issue states its targets for 12 states and 4 inputs; the default MPCs also predict
    # the rotor-speed lag (12 + n states), which the plant's speed loop needs on steps. The
    # lag-off MPCs assume ideal actuators, so they fly an ideal-actuator plant (motors off):
    # with motor dynamics and rotor inertia the spin-up reaction they do not model takes
    # the Crazyflie's yaw away (diverged at 6.3 s).
    lag_off = rotoropt.MpcConfig(actuator_lag=False)
    yield (
        "lmpc",
        "linear MPC, 12 states (lag off, ideal actuators)",
        lambda: rotoropt.LinearMpc(model, config=lag_off, compiled=compiled),
        False,
    )
    yield (
        "lmpc",
        "linear MPC, 12 + 4 states (default)",
        lambda: rotoropt.LinearMpc(model, compiled=compiled),
        True,
    )
    yield (
        "nmpc-rti",
        "nonlinear MPC RTI, 12 states (lag off, ideal actuators)",
        lambda: rotoropt.NonlinearMpc(model, config=lag_off, compiled=compiled),
        False,
    )
    yield (
        "nmpc-rti",
        "nonlinear MPC RTI, 12 + 4 states (default)",
        lambda: rotoropt.NonlinearMpc(model, compiled=compiled),
        True,
    )
    # The baseline in the same run: the RTI before the Riccati answer and the closed-form
    # inflow (the plant's 8 Newton steps in the prediction model, OSQP on every step).
    yield (
        "nmpc-rti-previous",
        "nonlinear MPC RTI, 12 + 4 states, previous path (8 inflow steps, OSQP every step)",
        lambda: rotoropt.NonlinearMpc(model, compiled=compiled, inflow_steps=8, riccati=False),
        True,
    )


def _target(key: str, median: float | None, p99: float | None) -> str:
    if median is None:
        return "baseline"
    text = f"median < {median * 1e3:g} ms" + (f", p99 < {p99 * 1e3:g} ms" if p99 else "")
    return text + (", p99 < 3 x median" if key == "nmpc-rti" else "")


def run(quick: bool = False) -> dict:
    """Closed-loop solve times: ``rows``, ``figures`` and ``markdown`` lines.

    A quick run flies 0.4 s on the SX virtual machine (no C compile), to check the code.
    """
    model = rotoropt.Model(rotoropt.load_vehicle("crazyflie"))
    reference = rotoropt.references.circle(1.0, 5.0, center=(0.0, 0.0, -1.0))
    duration = 0.4 if quick else 20.0
    compiled = False if quick else None
    case = f"crazyflie circle, {duration:g} s, 50 Hz, N = 20"
    rows, figures = [], []
    for key, label, make, motors in _controllers(model, compiled):
        start = time.perf_counter()
        controller = _Timed(make())
        built = time.perf_counter() - start
        result = rotoropt.fly(
            model,
            reference,
            controller=controller,
            duration=duration,
            compiled=compiled,
            motors=motors,
        )
        stats = controller.statistics()
        step = summary(np.asarray(controller.times) * 1e3)
        target_median, target_p99 = _TARGETS[key]
        rows.append(
            {
                "controller": label,
                "steps": len(controller.times),
                **{f"{k}_ms": step[k] for k in ("median", "q1", "q3")},
                "p99_ms": float(np.percentile(controller.times, 99)) * 1e3,
                "iterations": stats.iterations_median,
                "failures": stats.failures,
                "capped": stats.iteration_limited,
                "rmse_mm": result.metrics().rmse * 1e3,
                "build_s": built,
                "target": _target(key, target_median, target_p99),
            }
        )
        figures += [
            Figure(SECTION, case, f"{label}, time per control step", "ms", **step),
            Figure(SECTION, case, f"{label}, build", "s", built, built, built, 1),
        ]
    lines = [
        f"Crazyflie circle (r = 1 m, 0.2 Hz) through `rotoropt.fly` with motor dynamics "
        "(the lag-off rows: ideal actuators, as their model assumes), "
        f"{duration:g} s, 50 Hz, N = 20, 4 inputs; each control step timed around the whole "
        "controller call, Python included: median, interquartile range and 99th percentile "
        "over the flight's steps.",
        "",
        "| controller | steps | median (ms) | IQR (ms) | p99 (ms) | QP iterations (median) "
        "| failures | capped | RMSE (mm) | build (s) | target |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['controller']} | {r['steps']} | {r['median_ms']:.3f} | "
            f"{r['q1_ms']:.3f} - {r['q3_ms']:.3f} | {r['p99_ms']:.3f} | "
            f"{r['iterations']:g} | {r['failures']} | {r['capped']} | {r['rmse_mm']:.2f} | "
            f"{r['build_s']:.1f} | {r['target']} |"
        )
    by_key = {r["controller"]: r for r in rows}
    new = by_key.get("nonlinear MPC RTI, 12 + 4 states (default)")
    old = [r for r in rows if "previous path" in r["controller"]]
    if new and old:
        lines += [
            "",
            f"NMPC RTI (default) against the previous path in this run: median "
            f"{new['median_ms'] / old[0]['median_ms']:.3f} x, p99 "
            f"{new['p99_ms'] / old[0]['p99_ms']:.3f} x; p99 / median "
            f"{new['p99_ms'] / new['median_ms']:.2f}. "
            "QP iterations 0: the step took the exact Riccati answer (no inequality row "
            "active), OSQP otherwise.",
        ]
    lines += [
        "",
        "`capped`: steps stopped by the QP's iteration budget (their iterate is applied; "
        "the MPCs have no wall-clock cap unless `MpcConfig.real_time` asks for one). "
        "`build`: one construction, including compiling the NMPC's stage Jacobians to C "
        "(cached on disk afterwards)."
        + (
            " **Quick run: 0.4 s flights on the SX virtual machine, for checking only.**"
            if quick
            else ""
        ),
    ]
    return {"rows": rows, "figures": figures, "markdown": lines}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="0.4 s flights, SX VM")
    args = parser.parse_args(argv)
    print("\n".join(run(args.quick)["markdown"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
