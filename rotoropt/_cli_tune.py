"""CLI command ``tune``: gradient-based tuning of the cascaded PID, with a live progress line."""

from __future__ import annotations

import json
import sys

from ._model import Model
from ._tuning import tune_pid
from ._vehicle_file import load_vehicle


def register(commands) -> None:
    p = commands.add_parser("tune", help="tune the cascaded PID on the nonlinear closed loop")
    p.add_argument("vehicle", metavar="VEHICLE")
    p.add_argument("--objective", choices=("itae", "ise"), default="itae")
    p.add_argument("--ms-max", type=float, default=1.7, metavar="MS", help="Ms bound (1.7)")
    p.add_argument("--robust", action="store_true", help="mass/inertia +-20 %%, kT -10 %%")
    p.add_argument("--duration", type=float, default=5.0, metavar="S", help="per scenario (5)")
    p.add_argument("--max-iter", type=int, default=40, metavar="N", help="ipopt iterations (40)")
    p.add_argument("--no-compile", action="store_true", help="SX virtual machine only")
    p.add_argument("--out", metavar="GAINS.toml", help="write the tuned gains (for fly --gains)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.set_defaults(run=_tune)


def _tune(args) -> int:
    model = Model(load_vehicle(args.vehicle))

    def show(step) -> None:
        print(
            f"\r  start {step.start} iter {step.iteration:3d}  cost {step.cost:10.6f}  "
            f"violation {step.violation:9.2e}  {step.elapsed:6.1f} s",
            end="",
            file=sys.stderr,
            flush=True,
        )

    result = tune_pid(
        model,
        objective=args.objective,
        ms_max=args.ms_max,
        robust=args.robust,
        duration=args.duration,
        max_iter=args.max_iter,
        compile=not args.no_compile,
        progress=show,
    )
    print(file=sys.stderr)
    if args.out:
        result.save(args.out)
    if args.json:
        print(json.dumps(result.to_dict()))
    else:
        print(f"{model.vehicle.name}: {result.message}")
        print(f"  cost {result.initial_cost:.6g} -> {result.cost:.6g} in {result.wall_time:.1f} s")
        print(f"  {'loop':18s} {'Ms before':>9s} {'Ms after':>9s} {'GM dB':>7s} {'PM deg':>7s}")
        for name, m in result.margins.items():
            d = m.to_dict()
            gm = "inf" if d["gain_margin_db"] is None else f"{d['gain_margin_db']:.1f}"
            pm = "inf" if d["phase_margin_deg"] is None else f"{d['phase_margin_deg']:.1f}"
            print(
                f"  {name:18s} {result.initial_margins[name].ms:9.3f} {m.ms:9.3f} {gm:>7s} {pm:>7s}"
            )
        if args.out:
            print(f"  gains written to {args.out}")
    return 0 if result.feasible else 1
