"""CLI command ``tune``: gradient-based tuning of the cascaded PID, with a live progress line."""

from __future__ import annotations

import json
import sys

from rotoropt.cli._types import positive, positive_int


def _ms_bound(text: str) -> float:
    import argparse

    value = positive("Ms bound")(text)
    if value <= 1:
        raise argparse.ArgumentTypeError(
            f"Ms bound must be > 1 (the peak sensitivity of any loop is at least 1), got {text}"
        )
    return value


def register(commands) -> None:
    p = commands.add_parser("tune", help="tune the cascaded PID on the nonlinear closed loop")
    p.add_argument("vehicle", metavar="VEHICLE")
    p.add_argument("--objective", choices=("itae", "ise"), default="itae")
    p.add_argument("--ms-max", type=_ms_bound, default=1.7, metavar="MS", help="Ms bound (1.7)")
    p.add_argument("--robust", action="store_true", help="mass/inertia +-20 %%, kT -10 %%")
    # None: TuningOptions' default (the one place that states it).
    p.add_argument(
        "--duration", type=positive("duration", unit="s"), default=None, metavar="S",
        help="per scenario (TuningOptions' default, 3)",
    )  # fmt: skip
    p.add_argument(
        "--max-iter", type=positive_int("max-iter"), default=None, metavar="N",
        help="ipopt iterations (TuningOptions' default, 100)",
    )  # fmt: skip
    p.add_argument("--no-compile", action="store_true", help="SX virtual machine only")
    p.add_argument("--out", metavar="GAINS.toml", help="write the tuned gains (for fly --gains)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.set_defaults(run=_tune)


def _save(result, path) -> bool:
    """Write the gains; if that fails after all the tuning, print them so they are not lost."""
    try:
        result.save(path)
    except OSError as error:
        from rotoropt.pid._gains_file import gains_toml

        print(
            f"rotoropt tune: error: cannot write {path}: {error.strerror or error}; the tuned "
            "gains follow, save them as a .toml file:\n" + gains_toml(result.gains),
            file=sys.stderr,
        )
        return False
    return True


def _tune(args) -> int:
    from rotoropt._util.output import output_file
    from rotoropt.model._resolve import as_model
    from rotoropt.tuning._options import TuningOptions
    from rotoropt.tuning._tune import tune_pid

    if args.out is not None:
        output_file(args.out, what="--out")  # before minutes of tuning, not after
    model = as_model(args.vehicle)

    def show(step) -> None:
        print(
            f"\r  start {step.start} iter {step.iteration:3d}  cost {step.cost:10.6f}  "
            f"violation {step.violation:9.2e}  {step.elapsed:6.1f} s",
            end="",
            file=sys.stderr,
            flush=True,
        )

    given = {"duration": args.duration, "max_iter": args.max_iter}
    options = TuningOptions(
        objective=args.objective,
        ms_max=args.ms_max,
        robust=args.robust,
        compiled=not args.no_compile,
        **{k: v for k, v in given.items() if v is not None},
    )
    result = tune_pid(model, options, progress=show)
    print(file=sys.stderr)
    saved = _save(result, args.out) if args.out is not None else False
    if args.json:
        print(json.dumps(result.to_dict()))
    else:
        print(f"{model.vehicle.name}: {result.message}")
        print(f"  ipopt: {result.status} after {result.iterations} iterations")
        print(f"  cost {result.initial_cost:.6g} -> {result.cost:.6g} in {result.wall_time:.1f} s")
        header = f"{'Ms before':>9s} {'Ms after':>9s} {'GM dB':>7s} {'PM deg':>7s}"
        print(f"  {'at the plant input':22s} {header}")
        for name, m in result.input_margins.items():
            print(_margin_row(name, result.initial_input_margins[name].ms, m))
        print(
            f"  MIMO input disk margin {result.initial_disk_margin:.3f} -> {result.disk_margin:.3f}"
        )
        print(f"  {'per loop (outer open)':22s} {header}")
        for name, m in result.margins.items():
            print(_margin_row(name, result.initial_margins[name].ms, m))
        if any((m.to_dict()["gain_margin_db"] or 0) < 0 for m in result.margins.values()):
            print(
                "  a negative GM is a lower gain margin: |L| > 1 where the phase is -180 deg,\n"
                "  so that loop goes unstable if its gain drops by that many dB (conditionally\n"
                "  stable, usual with integral action); Ms bounds the closest approach to -1"
            )
        if saved:
            print(f"  gains written to {args.out}")
    if args.out is not None and not saved:
        return 2
    return 0 if result.feasible else 1


def _margin_row(name: str, ms_before: float, margins) -> str:
    d = margins.to_dict()
    gm = "inf" if d["gain_margin_db"] is None else f"{d['gain_margin_db']:.1f}"
    pm = "inf" if d["phase_margin_deg"] is None else f"{d['phase_margin_deg']:.1f}"
    return f"  {name:22s} {ms_before:9.3f} {margins.ms:9.3f} {gm:>7s} {pm:>7s}"
