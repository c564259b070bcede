"""CLI command ``rotoropt fly``: a closed-loop flight with the cascaded PID."""

from __future__ import annotations

import json
import math
import sys

from rotoropt.cli._types import positive, positive_int, real

_TRAJECTORIES = ("hold", "step", "circle", "figure8", "helix", "waypoints")
_METRIC_KEYS = ("rmse", "max_error", "settling_time", "overshoot", "energy", "saturated_fraction")


def register(commands) -> None:
    p = commands.add_parser(
        "fly",
        help="closed-loop flight with the cascaded PID (metrics, figure, CSV)",
        description="Fly VEHICLE in closed loop from hover at the origin (or at the start "
        "of the trajectory) and print the flight metrics.",
    )
    p.add_argument("vehicle", metavar="VEHICLE")
    _trajectory_options(p)
    _disturbance_options(p)
    _controller_options(p)
    _output_options(p)
    p.set_defaults(run=_fly)


def _trajectory_options(p) -> None:
    """The reference and the flight's length."""
    p.add_argument("--trajectory", choices=_TRAJECTORIES, default="hold", help="(hold)")
    p.add_argument(
        "--target",
        nargs=3,
        type=real,
        metavar=("N", "E", "D"),
        help="hold or step target, NED m (hold: 0 0 0; step: 1 0 0); z is down, so -1 is 1 m "
        "up; only for --trajectory hold or step",
    )
    p.add_argument(
        "--radius",
        type=positive("radius", unit="m"),
        metavar="M",
        help="circle/helix radius, figure-eight size, waypoint square side (1 m); "
        "not for hold or step",
    )
    p.add_argument(
        "--period",
        type=positive("period", unit="s"),
        metavar="S",
        help="lap time of circle, figure8, helix (5 s)",
    )
    p.add_argument(
        "--duration", type=positive("duration", unit="s"), default=10.0, metavar="S",
        help="seconds (10)",
    )  # fmt: skip


def _disturbance_options(p) -> None:
    """Wind, gust and a rotor failure."""
    p.add_argument(
        "--wind",
        nargs=3,
        type=real,
        metavar=("N", "E", "D"),
        help="constant wind velocity, NED m/s (the air's motion: 2 0 0 blows towards the north)",
    )
    p.add_argument(
        "--gust",
        type=real,
        metavar="M_S",
        help="(1 - cos) gust of this peak speed (m/s) blowing towards the north (from the "
        "south; negative: towards the south), from t = 1 s for 2 s",
    )
    p.add_argument(
        "--fail-rotor",
        type=positive_int("rotor", note=" (rotors are numbered from 1, as in `rotoropt show`)"),
        metavar="I",
        help="rotor I (1-based, as in `rotoropt show`) fails completely at --at",
    )
    p.add_argument(
        "--at",
        type=real,
        metavar="S",
        help="time of the rotor failure, within the flight (1 s); needs --fail-rotor",
    )


def _controller_options(p) -> None:
    """The controller, its gains, and the reference's slowing."""
    p.add_argument(
        "--gains", metavar="FILE", help="PID gains TOML (missing keys from the vehicle's defaults)"
    )
    p.add_argument(
        "--controller",
        choices=("pid", "lmpc", "nmpc"),
        default="pid",
        help="cascaded PID, linear MPC or nonlinear MPC (real-time iteration) (pid)",
    )
    p.add_argument(
        "--time-scale",
        metavar="K",
        help="fly the trajectory K times slower (a number >= 1), or 'auto': the least "
        "slowing that keeps its tilt and thrust demand within the limits (see the "
        "feasibility line)",
    )
    p.add_argument(
        "--real-time",
        type=float,
        metavar="S",
        help="MPC only: opt-in wall-clock cap on each QP solve (s), as on a flight computer; "
        "the flight then depends on the machine's speed and load (default: no cap, only "
        "the iteration budget)",
    )


def _output_options(p) -> None:
    """Figure, CSV and JSON outputs."""
    p.add_argument("--plot", metavar="FILE", help="save a figure of the flight (PNG, PDF, ...)")
    p.add_argument("--csv", metavar="FILE", help="save every signal as CSV")
    p.add_argument(
        "--json",
        action="store_true",
        help="print the metrics as one JSON object: " + ", ".join(_METRIC_KEYS),
    )


_GUST_START, _GUST_LENGTH = 1.0, 2.0
_CURVES = ("circle", "figure8", "helix", "waypoints")


def check_options(args) -> None:
    """Refuse options this trajectory or flight would silently ignore (before any work)."""
    curve = args.trajectory in _CURVES
    if args.target is not None and curve:
        raise ValueError(
            f"--target applies to --trajectory hold or step; {args.trajectory} starts at its "
            "own first point and would ignore it"
        )
    if args.radius is not None and not curve:
        raise ValueError(f"--radius applies to {', '.join(_CURVES)}, not {args.trajectory}")
    if args.period is not None and args.trajectory not in ("circle", "figure8", "helix"):
        raise ValueError(f"--period applies to circle, figure8 and helix, not {args.trajectory}")
    if args.at is not None and args.fail_rotor is None:
        raise ValueError("--at is the time of a rotor failure; give --fail-rotor I with it")
    at = 1.0 if args.at is None else args.at
    if args.fail_rotor is not None and not 0 <= at < args.duration:
        raise ValueError(
            f"--at {at:g}: the rotor failure must happen within the flight, "
            f"0 <= at < --duration {args.duration:g} s"
        )
    if args.gust and args.duration <= _GUST_START:
        raise ValueError(
            f"--gust starts at t = {_GUST_START:g} s, after the {args.duration:g} s flight ends"
        )


def _reference(args):
    from rotoropt import references as refs

    r = 1.0 if args.radius is None else args.radius
    period = 5.0 if args.period is None else args.period
    if args.trajectory == "hold":
        return refs.hold(args.target or (0.0, 0.0, 0.0))
    if args.trajectory == "step":
        return refs.step(args.target or (1.0, 0.0, 0.0))
    if args.trajectory == "circle":
        return refs.circle(r, period)
    if args.trajectory == "figure8":
        return refs.figure_eight(r, period)
    if args.trajectory == "helix":
        return refs.helix(r, period, 0.5)
    square = [(0, 0, -1), (r, 0, -1), (r, r, -1), (0, r, -1), (0, 0, -1)]
    return refs.waypoints(square, speed=1.0)


def _disturbances(args, n_rotors: int):
    from rotoropt.disturbances._models import Disturbances, Gust, RotorFault

    faults = ()
    if args.fail_rotor is not None:
        if not 1 <= args.fail_rotor <= n_rotors:
            raise ValueError(
                f"--fail-rotor {args.fail_rotor}: the vehicle has rotors 1..{n_rotors} (1-based)"
            )
        at = 1.0 if args.at is None else args.at
        faults = (RotorFault(args.fail_rotor - 1, at=at, effectiveness=0.0),)  # 0-based inside
    gust = None
    if args.gust:
        gust = Gust((args.gust, 0.0, 0.0), start=_GUST_START, duration=_GUST_LENGTH)
    return Disturbances(wind=tuple(args.wind or (0.0, 0.0, 0.0)), gust=gust, faults=faults)


def _fly(args) -> int:
    check_options(args)
    plot, csv = _output_paths(args)
    from rotoropt.pid._gains import default_gains
    from rotoropt.pid._gains_file import load_gains
    from rotoropt.sim._fly import fly
    from rotoropt.sim._setup import check_flight_arguments, resolve_model

    _check_real_time(args)
    model = resolve_model(args.vehicle)
    gains = default_gains(model)
    if args.gains:
        gains = load_gains(args.gains, base=gains)
    reference = _reference(args)
    disturbances = _disturbances(args, model.n_rotors)
    # Before sampling the reference over the flight or building an MPC.
    check_flight_arguments(args.duration, 1e-3, disturbances, reference)
    reference, demand = _feasible(args, model, reference)
    result = fly(
        model,
        reference,
        controller=_controller(args, model, reference),
        gains=gains,
        disturbances=disturbances,
        duration=args.duration,
    )
    metrics = result.metrics().to_dict()
    _write_outputs(result, plot, csv)
    if not demand.feasible:
        print(f"warning: {demand.summary()}; --time-scale auto slows it down", file=sys.stderr)
    solver = _solver_statistics(result.controller_info) if args.controller != "pid" else None
    if args.json:
        out = {key: metrics[key] for key in _METRIC_KEYS}
        if solver is not None:
            out["mpc"] = solver
        print(json.dumps(out))
    else:
        _print_report(args, model, result, demand, metrics, solver, plot, csv)
    return 0


def _output_paths(args):
    """The ``--plot`` and ``--csv`` paths, checked before the flight."""
    from rotoropt._util.output import FIGURE_SUFFIXES, output_file

    plot = (
        None
        if args.plot is None
        else output_file(args.plot, what="--plot", suffixes=FIGURE_SUFFIXES)
    )
    csv = None if args.csv is None else output_file(args.csv, what="--csv")
    if plot is not None and csv is not None and plot.resolve() == csv.resolve():
        raise ValueError(f"--plot and --csv name the same file {str(plot)!r}")
    return plot, csv


def _check_real_time(args) -> None:
    if args.real_time is not None and args.controller == "pid":
        raise ValueError("--real-time caps the MPC's solver: use it with --controller lmpc/nmpc")
    if args.real_time is not None and not (math.isfinite(args.real_time) and args.real_time > 0):
        raise ValueError(f"--real-time {args.real_time}: must be a positive number of seconds")


def _controller(args, model, reference):
    """``"pid"``, or the MPC named by ``--controller`` (it previews ``reference``)."""
    if args.controller == "pid":
        return "pid"
    from rotoropt.mpc._config import MpcConfig
    from rotoropt.mpc._linear import LinearMpc
    from rotoropt.mpc._nonlinear import NonlinearMpc

    kind = LinearMpc if args.controller == "lmpc" else NonlinearMpc
    config = MpcConfig(real_time=args.real_time)
    return kind(model, reference=reference, config=config)


_UNITS = {"rmse": "m", "max_error": "m", "settling_time": "s", "energy": "J", "peak_current": "A"}


def _print_report(args, model, result, demand, metrics, solver, plot, csv) -> None:
    """The flight's metrics as text, one per line, with the solver and file lines."""
    label = args.controller.upper()
    print(f"{model.vehicle.name}: {args.trajectory} for {result.time[-1]:.2f} s ({label})")
    print(f"  feasibility        {demand.summary()}")
    for key in (*_METRIC_KEYS, "peak_current"):
        value = metrics[key]
        text = "n/a" if value is None else f"{value:.4g} {_UNITS.get(key, '')}".strip()
        print(f"  {key:18s} {text}")
    if solver is not None:
        cap = "no wall-clock cap" if args.real_time is None else f"{args.real_time:g} s cap"
        print(
            f"  solver             {solver['steps']} steps, {solver['iteration_limited']} at the "
            f"iteration budget, {solver['time_limited']} time-limited ({cap}), "
            f"{solver['failures']} failed"
        )
    for label, path in (("figure", plot), ("csv", csv)):
        if path:
            print(f"  {label} written to {path}")


_SOLVER_KEYS = ("steps", "failures", "iteration_limited", "time_limited", "reinitialised")


def _solver_statistics(info: dict) -> dict:
    """The MPC's step counts from a flight's ``controller_info``."""
    return {key: int(info.get(key, 0)) for key in _SOLVER_KEYS}


def _feasible(args, model, reference):
    """The reference, slowed by ``--time-scale``, and its demand over the flight."""
    from rotoropt.references._demand import TimeScaled, feasible_time_scale, reference_demand

    text = args.time_scale
    if text is not None:
        if text == "auto":
            factor = feasible_time_scale(model, reference, args.duration)
        else:
            try:
                factor = float(text)
            except ValueError:
                factor = math.nan
            if not (math.isfinite(factor) and factor >= 1.0):
                raise ValueError(f"--time-scale {text}: give a number >= 1 or 'auto'")
        if factor != 1.0:
            reference = TimeScaled(reference, factor)
    return reference, reference_demand(model, reference, args.duration)


def _write_outputs(result, plot, csv) -> None:
    """Write the figure and the CSV together: both files appear, or neither does."""
    from rotoropt._util.output import atomic_write_many, figure_format

    items = []
    if plot is not None:
        from rotoropt.plotting import plot_flight

        figure, kind = plot_flight(result), figure_format(plot)
        items.append((plot, lambda tmp: figure.savefig(tmp, dpi=110, format=kind)))
    if csv is not None:
        items.append((csv, result.write_csv))
    atomic_write_many(items)
