"""MPC solve times in closed loop (issue 6): ``run(quick) -> dict`` and ``__main__``.

Each controller flies the Crazyflie circle (radius 1 m, 0.2 Hz) through
:func:`rotoropt.fly` (motor dynamics and speed loop in the plant) at 50 Hz with
N = 20; the time of every control step is measured inside the controller with
``time.perf_counter`` around the whole call (reference preview, disturbance
estimate, QP vectors, solve, bookkeeping), so Python overhead is included.

    python benchmarks/mpc.py [--quick]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import rotoropt  # noqa: E402

_TARGETS = {"lmpc": (0.3e-3, 1e-3), "nmpc-rti": (2e-3, None)}


def _controllers(model):
    # The issue states its targets for 12 states and 4 inputs; the default MPCs also predict
    # the rotor-speed lag (12 + n states), which the plant's speed loop needs on steps.
    lag_off = rotoropt.MpcConfig(actuator_lag=False)
    yield (
        "lmpc",
        "linear MPC, 12 states (lag off)",
        lambda: rotoropt.LinearMpc(model, config=lag_off),
    )
    yield "lmpc", "linear MPC, 12 + 4 states (default)", lambda: rotoropt.LinearMpc(model)
    yield (
        "nmpc-rti",
        "nonlinear MPC RTI, 12 states (lag off)",
        lambda: rotoropt.NonlinearMpc(model, config=lag_off),
    )
    yield (
        "nmpc-rti",
        "nonlinear MPC RTI, 12 + 4 states (default)",
        lambda: rotoropt.NonlinearMpc(model),
    )


def run(quick: bool = False) -> dict:
    """Closed-loop solve times; ``rows`` of dicts and a ``markdown`` table."""
    model = rotoropt.Model(rotoropt.load_vehicle("crazyflie"))
    reference = rotoropt.circle(1.0, 5.0, center=(0.0, 0.0, -1.0))
    duration = 4.0 if quick else 20.0
    rows = []
    for key, label, make in _controllers(model):
        start = time.perf_counter()
        controller = make()
        built = time.perf_counter() - start
        result = rotoropt.fly(model, reference, controller=controller, duration=duration)
        stats = controller.statistics()
        target_median, target_p99 = _TARGETS[key]
        rows.append(
            {
                "controller": label,
                "steps": stats.steps,
                "median_ms": stats.solve_time_median * 1e3,
                "p99_ms": stats.solve_time_p99 * 1e3,
                "iterations": stats.iterations_median,
                "failures": stats.failures,
                "capped": stats.iteration_limited,
                "rmse_mm": result.metrics().rmse * 1e3,
                "build_s": built,
                "target": f"median < {target_median * 1e3:g} ms"
                + (f", p99 < {target_p99 * 1e3:g} ms" if target_p99 else ""),
            }
        )
    lines = [
        f"Crazyflie circle (r = 1 m, 0.2 Hz) through `rotoropt.fly` with motor dynamics, "
        f"{duration:g} s, 50 Hz, N = 20, 4 inputs; per control step, Python included.",
        "",
        "| controller | steps | median (ms) | p99 (ms) | QP iterations (median) | failures "
        "| capped | RMSE (mm) | build (s) | target |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['controller']} | {r['steps']} | {r['median_ms']:.3f} | {r['p99_ms']:.3f} | "
            f"{r['iterations']:g} | {r['failures']} | {r['capped']} | {r['rmse_mm']:.2f} | "
            f"{r['build_s']:.1f} | {r['target']} |"
        )
    lines += [
        "",
        "`capped`: steps stopped by the iteration or time cap (their iterate is applied). "
        "`build` includes compiling the NMPC's stage Jacobians to C on the first run "
        "(cached on disk afterwards).",
    ]
    return {"rows": rows, "markdown": "\n".join(lines)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="4 s flights instead of 20 s")
    args = parser.parse_args(argv)
    print(run(args.quick)["markdown"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
