"""CLI command ``rotoropt identify``: fit a vehicle's parameters to a flight log."""

from __future__ import annotations

import json
import sys

from rotoropt.cli._types import positive


def register(commands) -> None:
    p = commands.add_parser(
        "identify",
        help="fit vehicle parameters to a flight log (rotoropt CSV, mapped CSV, PX4 .ulg)",
        description="Fit the parameters named by --fit to LOG by multiple-shooting least "
        "squares on VEHICLE's own model; every other value of VEHICLE stays fixed. LOG is a "
        "rotoropt CSV (fly --csv), a column-mapping .toml of another CSV, or a PX4 .ulg.",
    )
    p.add_argument("vehicle", metavar="VEHICLE")
    p.add_argument("log", metavar="LOG")
    p.add_argument(
        "--fit",
        default="k_thrust,k_torque,inertia",
        metavar="NAMES",
        help="comma-separated parameters (k_thrust,k_torque,inertia); also inertia_products, "
        "mass, drag, rotor_drag, k_e, resistance, k_df, rotor_inertia, NAME[i] for rotor i "
        "(from 0), NAME[:] for each rotor",
    )
    p.add_argument(
        "--segment", type=positive("segment", unit="s"), default=0.25, metavar="S",
        help="shooting segment length (0.25 s)",
    )  # fmt: skip
    p.add_argument(
        "--rate", type=positive("rate", unit="Hz"), metavar="HZ",
        help="resample the log to this rate (default: its own; .ulg 100 Hz)",
    )  # fmt: skip
    p.add_argument(
        "--no-rotor-inertia", action="store_true",
        help="fit a model without rotor inertia (for simulators without it)",
    )  # fmt: skip
    p.add_argument("--out", metavar="FITTED.toml", help="write the identified vehicle file")
    p.add_argument("--plot", metavar="FILE", help="save a figure of the residuals (PNG, PDF, ...)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.set_defaults(run=_identify)


def _identify(args) -> int:
    from rotoropt._util.output import FIGURE_SUFFIXES, atomic_write_many, figure_format, output_file
    from rotoropt.identification import identify, read_log
    from rotoropt.model import Model, as_vehicle

    # Every destination and input is checked before the fit starts.
    out = None if args.out is None else output_file(args.out, what="--out", suffixes=(".toml",))
    plot = (
        None
        if args.plot is None
        else output_file(args.plot, what="--plot", suffixes=FIGURE_SUFFIXES)
    )
    if out is not None and plot is not None and out.resolve() == plot.resolve():
        raise ValueError(f"--out and --plot name the same file {str(out)!r}")
    vehicle = as_vehicle(args.vehicle)
    log = read_log(args.log, rate=args.rate)
    model = Model(vehicle, rotor_inertia=not args.no_rotor_inertia)
    result = identify(vehicle, log, args.fit, model=model, segment=args.segment)
    items = []
    if out is not None:
        if result.vehicle is None:
            print(
                f"rotoropt identify: error: no vehicle file written: {result.vehicle_problem}",
                file=sys.stderr,
            )
        else:
            text = result.vehicle_toml()
            items.append((out, lambda tmp: tmp.write_text(text, encoding="utf-8")))
    if plot is not None:
        figure, kind = result.plot(), figure_format(plot)
        items.append((plot, lambda tmp: figure.savefig(tmp, dpi=110, format=kind)))
    atomic_write_many(items)
    if args.json:
        print(json.dumps(result.to_dict()))
    else:
        _print(result, out if items and out is not None and result.vehicle else None, plot)
    if out is not None and result.vehicle is None:
        return 1
    return 0 if result.success else 1


def _print(result, out, plot) -> None:
    print(f"{result.log_source}: {result.time.size} samples, Levenberg-Marquardt {result.message}")
    print(f"  {'parameter':16s} {'value':>12s} {'95 % interval':>12s} {'start':>12s}")
    for j, name in enumerate(result.names):
        half = 1.959963984540054 * result.std_error[j]
        print(
            f"  {name:16s} {result.value[j]:12.5g} {'+-' + format(half, '.3g'):>12s} "
            f"{result.nominal[j]:12.5g}"
        )
    print(f"  identifiability: {result.identifiability.summary()}")
    if result.at_bound:
        print(f"  on a bound (set by it, not by the data): {', '.join(result.at_bound)}")
    rms = ", ".join(f"{k} {v:.3g}" for k, v in result.rms.items())
    print(f"  residual RMS (SI): {rms}")
    if result.vehicle_problem:
        print(f"  no valid vehicle: {result.vehicle_problem}")
    for label, path in (("vehicle file", out), ("figure", plot)):
        if path is not None:
            print(f"  {label} written to {path}")
