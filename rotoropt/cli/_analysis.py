"""CLI commands about operating points: ``trim``, ``linearize``, ``failures``."""

from __future__ import annotations

import json
import math

from rotoropt.cli._types import angle_deg, fraction, positive, real


def _flight_options(p) -> None:
    p.add_argument("vehicle", metavar="VEHICLE")
    p.add_argument(
        "--yaw", type=angle_deg, metavar="DEG", help="body yaw, degrees (default: the heading)"
    )
    p.add_argument("--climb", type=real, default=0.0, metavar="M_S", help="climb rate, up (0)")
    p.add_argument(
        "--forward", type=real, default=0.0, metavar="M_S", help="ground speed along heading (0)"
    )
    p.add_argument(
        "--heading", type=angle_deg, default=0.0, metavar="DEG", help="track, degrees (0 = north)"
    )
    p.add_argument(
        "--turn-radius", type=real, metavar="M", help="coordinated turn, positive to the right"
    )
    p.add_argument(
        "--wind", type=real, nargs=3, default=(0.0, 0.0, 0.0), metavar=("N", "E", "D"),
        help="wind velocity in NED, m/s (the air's motion)",
    )  # fmt: skip
    p.add_argument("--json", action="store_true", help="print one JSON object")


def register(commands) -> None:
    p = commands.add_parser("trim", help="trim a vehicle in hover, climb, forward flight or a turn")
    _flight_options(p)
    p.set_defaults(run=_trim)

    p = commands.add_parser("linearize", help="linear model, modes and controllability at a trim")
    _flight_options(p)
    inputs = p.add_mutually_exclusive_group()
    inputs.add_argument("--motors", action="store_true", help="voltages in, rotor speeds as states")
    inputs.add_argument("--wrench", action="store_true", help="inputs [T, M_x, M_y, M_z]")
    p.add_argument(
        "--discrete", type=positive("DT", unit="s"), metavar="DT",
        help="zero-order hold at DT seconds",
    )  # fmt: skip
    p.set_defaults(run=_linearize)

    p = commands.add_parser("failures", help="control authority (ACAI) with each rotor failed")
    p.add_argument("vehicle", metavar="VEHICLE")
    p.add_argument(
        "--effectiveness", type=fraction("effectiveness"), default=0.0, metavar="ETA",
        help="fraction of its maximum thrust the degraded rotor keeps, in [0, 1] (0 = failed): "
        "a bound on its thrust, whereas RotorFault.effectiveness in `fly` scales its k_thrust "
        "and k_torque",
    )  # fmt: skip
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run=_failures)


def _trim_of(args):
    from rotoropt.analysis._trim import trim
    from rotoropt.model._resolve import as_model

    model = as_model(args.vehicle)
    point = trim(
        model,
        yaw=None if args.yaw is None else math.radians(args.yaw),
        climb=args.climb,
        forward=args.forward,
        heading=math.radians(args.heading),
        turn_radius=args.turn_radius,
        wind=args.wind,
    )
    return model, point


def _trim(args) -> int:
    import numpy as np

    model, point = _trim_of(args)
    if args.json:
        print(json.dumps(point.to_dict()))
        return 0
    s = point.state
    print(f"{model.vehicle.name}: {point.condition.describe()}")
    print(
        f"  solver {point.solver}, {point.iterations} iterations, {1e3 * point.wall_time:.2f} ms, "
        f"residual {point.residual:.2e}"
    )
    deg = (np.degrees(s[6:9]) + 180.0) % 360.0 - 180.0  # displayed in [-180, 180)
    print(f"  attitude      roll {deg[0]:8.3f} deg  pitch {deg[1]:8.3f} deg  yaw {deg[2]:8.3f} deg")
    print(f"  body velocity u {s[3]:8.3f} m/s    v {s[4]:8.3f} m/s    w {s[5]:8.3f} m/s")
    print(f"  body rates    p {s[9]:8.4f} rad/s  q {s[10]:8.4f} rad/s  r {s[11]:8.4f} rad/s")
    print("\n  rotor  speed(rad/s)  voltage(V)  current(A)  thrust(N)")
    for i in range(model.n_rotors):
        print(
            f"  {i + 1:5d}  {point.rotor_speed[i]:12.2f}  {point.voltage[i]:10.3f}  "
            f"{point.current[i]:10.3f}  {point.thrust[i]:9.4f}"
        )
    print(
        f"\n  electrical power {point.power:.2f} W, total thrust {point.total_thrust:.4f} N "
        f"(weight {model.vehicle.weight:.4f} N)"
    )
    print(f"  active limits: {', '.join(point.active_limits) or 'none'}")
    return 0


def _linearize(args) -> int:
    import numpy as np

    from rotoropt.analysis._linearise import linearize
    from rotoropt.analysis._modes import controllability, modes, motor_time_constants

    model, point = _trim_of(args)
    kind = "voltage" if args.motors else "wrench" if args.wrench else "rotor_speed"
    system = linearize(model, point, inputs=kind, discrete_dt=args.discrete)
    eigenvalues = np.linalg.eigvals(np.asarray(system.A, dtype=float))
    found = modes(system)
    control_result = controllability(system)
    if args.json:
        out = {
            "A": np.asarray(system.A).tolist(),
            "B": np.asarray(system.B).tolist(),
            "C": np.asarray(system.C).tolist(),
            "D": np.asarray(system.D).tolist(),
            "states": list(system.state_labels),
            "inputs": list(system.input_labels),
            "outputs": list(system.output_labels),
            "eigenvalues": [[float(e.real), float(e.imag)] for e in eigenvalues],
            "dt": system.dt if system.isdtime(strict=True) else None,
            "modes": [m.to_dict() for m in found],
            "controllable": control_result.controllable,
            "controllability_rank": control_result.rank,
            "controllability_margin": control_result.margin,
            "trim": point.to_dict(),
        }
        print(json.dumps(out))
        return 0
    timing = f"discrete, dt = {system.dt:g} s" if system.isdtime(strict=True) else "continuous"
    print(f"{model.vehicle.name}: linear model at {point.condition.describe()} ({timing})")
    print(f"  states  {', '.join(system.state_labels)}")
    print(f"  inputs  {', '.join(system.input_labels)}")
    print("\n  modes (continuous time)")
    print("  eigenvalue (1/s)          omega_n(rad/s)  damping  tau(s)     moves")
    for m in found:
        tau = "inf" if math.isinf(m.time_constant) else f"{m.time_constant:9.4g}"
        eig = f"{m.eigenvalue.real:10.4g} {m.eigenvalue.imag:+10.4g}j"
        moved = ", ".join(f"{name} {weight:.2f}" for name, weight in m.participation[:4])
        if m.multiplicity > 1:  # the integrators: one line, the states their subspace moves
            names = ", ".join(name for name, _ in m.participation)
            moved = f"{m.multiplicity} integrators: {names}"
        print(f"  {eig}  {m.natural_frequency:14.4g}  {m.damping:7.3f}  {tau:>9s}  {moved}")
    if kind == "voltage" and not system.isdtime(strict=True):
        taus = ", ".join(f"{t * 1e3:.2f}" for t in motor_time_constants(system))
        print(f"\n  motor time constants (ms): {taus}")
    print(
        f"\n  controllability: rank {control_result.rank} of {control_result.n_states}, "
        f"margin {control_result.margin:.3e} (smallest/largest singular value, scaled)"
    )
    return 0


def _failures(args) -> int:
    from rotoropt.analysis._acai import acai, failure_analysis
    from rotoropt.model._resolve import as_model

    model = as_model(args.vehicle)
    rows = failure_analysis(model, effectiveness=args.effectiveness)
    healthy = acai(model)
    if args.json:
        out = {
            "vehicle": model.vehicle.name,
            "acai_healthy": healthy,
            "effectiveness": args.effectiveness,
            "failures": [row.to_dict() for row in rows],
        }
        print(json.dumps(out))
        return 0
    spins = "".join("P" if s > 0 else "N" for s in model.spin)
    print(
        f"{model.vehicle.name} ({model.n_rotors} rotors, spins {spins}; P = clockwise from above)"
    )
    print(f"  ACAI healthy: {healthy:.4g} (N, N m; > 0 means hover is controllable)")
    what = "failed" if args.effectiveness == 0 else f"at {args.effectiveness:g} of its thrust"
    print(f"\n  rotor {what:>10s}  ACAI       controllable  can hover  power(W)  speeds(rad/s)")
    for row in rows:
        speeds = "-" if row.rotor_speed is None else " ".join(f"{w:.0f}" for w in row.rotor_speed)
        power = "-" if row.power is None else f"{row.power:.1f}"
        controllable = "yes" if row.controllable else "no"
        can_hover = "yes" if row.can_hover else "no"
        print(
            f"  {row.rotor:5d}  {'':>10s}  {row.acai:+.4f}  {controllable:>12s}"
            f"  {can_hover:>9s}  {power:>8s}  {speeds}"
        )
    return 0
