"""CLI commands about vehicles: ``vehicles``, ``show``, ``simulate``."""

from __future__ import annotations

import math

from rotoropt.cli._types import at_least, positive


def register(commands) -> None:
    p = commands.add_parser("vehicles", help="list the preset vehicles")
    p.set_defaults(run=_vehicles)

    p = commands.add_parser("show", help="a vehicle's parameters, allocation and hover speeds")
    p.add_argument("vehicle", metavar="VEHICLE")
    p.set_defaults(run=_show)

    p = commands.add_parser(
        "simulate", help="open-loop run from hover with a small rotor-speed perturbation"
    )
    p.add_argument("vehicle", metavar="VEHICLE")
    p.add_argument(
        "--duration", type=positive("duration", unit="s"), default=2.0, metavar="S",
        help="seconds (2)",
    )  # fmt: skip
    p.add_argument(
        "--dt", type=positive("dt", unit="s"), default=1e-3, metavar="S", help="RK4 step (0.001 s)"
    )
    p.add_argument(
        "--perturbation",
        type=at_least("perturbation", -1.0),
        default=0.01,
        metavar="FRACTION",
        help="relative speed-up of rotor 1 (0.01)",
    )
    p.add_argument("--motors", action="store_true", help="with BLDC motor dynamics (voltages)")
    p.add_argument("--plot", metavar="FILE.png", help="save a figure of the run")
    p.set_defaults(run=_simulate)


# Below this, hover takes more than ~77 % of full thrust; designs aim at about 2 (hover
# at half thrust) to keep authority for attitude control (docs/vehicle-files.md).
_MIN_THRUST_TO_WEIGHT = 1.3


def _vehicles(args) -> int:
    from rotoropt.vehicle._file import load_vehicle, preset_names

    for name in preset_names():
        vehicle = load_vehicle(name)
        print(
            f"{name:14s} {vehicle.n_rotors} rotors, {vehicle.mass:7.3f} kg  {vehicle.description}"
        )
    return 0


def _show(args) -> int:
    import warnings

    from rotoropt.errors import ImplausibleVehicleWarning
    from rotoropt.model._resolve import as_model

    with warnings.catch_warnings():  # printed below, with the rest of the description
        warnings.simplefilter("ignore", ImplausibleVehicleWarning)
        model = as_model(args.vehicle)
    vehicle = model.vehicle
    _print_body(vehicle)
    _print_rotors(vehicle, model)
    print("\n  " + _power_model_line(vehicle, model))
    _print_motors(vehicle)
    _print_allocation(model)
    _print_hover(vehicle, model)
    _print_checks(vehicle, model)
    return 0


def _print_body(vehicle) -> None:
    """Name, source, mass, gravity, inertia and airframe drag."""
    print(f"{vehicle.name}  ({vehicle.source})")
    if vehicle.citation:
        print(f"  source: {vehicle.citation}")
    print(f"  mass          {vehicle.mass:.4g} kg")
    print(f"  gravity       {vehicle.gravity:.4g} m/s^2")
    inertia = vehicle.inertia_matrix
    print("  inertia       kg m^2")
    for row in inertia:
        print("                " + "  ".join(f"{v:11.4e}" for v in row))
    print(
        f"  aero          drag [c_x, c_y, c_z] = {list(vehicle.aero.drag)} N/(m/s)^2, "
        f"rotor drag k_h = {vehicle.aero.rotor_drag:.3g} N s/m per rad/s"
    )


def _print_rotors(vehicle, model) -> None:
    """One line per rotor: position, spin, coefficients, propeller model, speed limit."""
    print(
        "\n  rotor  arm(m)  angle(deg)  height(m)  spin  k_thrust(N/(rad/s)^2)  "
        "k_torque(N m/(rad/s)^2)  model      Omega_max(rad/s)"
    )
    for i, rotor in enumerate(vehicle.rotors):
        print(
            f"  {i + 1:5d}  {rotor.arm:6.3f}  {math.degrees(rotor.angle):10.1f}  "
            f"{rotor.height:9.3f}  {'cw' if rotor.spin > 0 else 'ccw':>4s}  "
            f"{model.k_thrust[i]:21.4e}  {model.k_torque[i]:23.4e}  "
            f"{rotor.propeller.model:9s}  {model.omega_max[i]:16.1f}"
        )


def _print_motors(vehicle) -> None:
    """One line per motor: its constants and supply voltage."""
    print("\n  motor  k_e(V s/rad)  k_tau(N m/A)  R(ohm)  k_df(N m s/rad)  J(kg m^2)  v_max(V)")
    for i, rotor in enumerate(vehicle.rotors):
        m = rotor.motor
        print(
            f"  {i + 1:5d}  {m.k_e:12.4e}  {m.torque_constant:12.4e}  {m.resistance:6.3f}  "
            f"{m.k_df:15.3e}  {m.rotor_inertia:9.2e}  {m.v_max:8.2f}"
        )


def _print_allocation(model) -> None:
    print("\n  allocation  [T_total (N), M_x, M_y, M_z (N m)] = A @ Omega^2 (rad/s)^2")
    for label, row in zip(("T_total", "M_x", "M_y", "M_z"), model.allocation, strict=True):
        print(f"  {label:>8s}  " + "  ".join(f"{v:11.4e}" for v in row))


def _print_hover(vehicle, model) -> None:
    """The hover operating point: each rotor's speed, thrust, voltage and current."""
    import numpy as np

    from rotoropt.analysis._allocation import hover_rotor_speeds
    from rotoropt.physics._rigid_body import N_BODY_STATES

    omega = hover_rotor_speeds(model)
    _, _, thrust, torque = model.wrench(np.zeros(N_BODY_STATES), omega, np.zeros(3))
    volts = np.asarray(model.hold_voltage(omega, torque)).ravel()
    current, power = model.electrical(np.concatenate([np.zeros(N_BODY_STATES), omega]), volts)
    thrust = np.asarray(thrust).ravel()
    print(
        "\n  hover (balances the weight "
        f"{vehicle.weight:.4g} N; thrust-to-weight at v_max "
        f"{float(model.k_thrust @ model.omega_max**2) / vehicle.weight:.2f})"
    )
    print("  rotor  Omega(rad/s)  Omega(rpm)  thrust(N)  voltage(V)  current(A)")
    for i in range(vehicle.n_rotors):
        print(
            f"  {i + 1:5d}  {omega[i]:12.1f}  {omega[i] * 60 / (2 * math.pi):10.0f}  "
            f"{thrust[i]:9.4f}  {volts[i]:10.3f}  {float(current[i]):10.3f}"
        )
    print(f"  electrical power {float(power):.2f} W")
    print(f"  {_merit_line(model)}")
    inertia_note = "included" if model.rotor_inertia else "off"
    print(f"  rotor inertia (gyroscopic moment, spin-up reaction) {inertia_note}")


def _print_checks(vehicle, model) -> None:
    """The allocation's conditioning and the plausibility warnings."""
    from rotoropt.vehicle._plausibility import allocation_condition, vehicle_warnings

    print(f"\n  allocation condition number (rows scaled) {allocation_condition(vehicle):.3g}")
    found = list(vehicle_warnings(vehicle))
    ratio = float(model.k_thrust @ model.omega_max**2) / vehicle.weight
    if ratio < _MIN_THRUST_TO_WEIGHT:
        found.append(
            f"thrust-to-weight {ratio:.2f} at v_max is below {_MIN_THRUST_TO_WEIGHT}: hover "
            f"takes {100 / ratio:.0f} % of full thrust, leaving little for control"
        )
    print(f"  plausibility: {len(found)} warning{'s' if len(found) != 1 else ''}")
    for message in found:
        print(f"  warning: {message}")


def _power_model_line(vehicle, model) -> str:
    """One line saying which rotors follow momentum theory outside hover."""
    momentum = set(model.momentum_rotors)
    quadratic = [i for i, r in enumerate(vehicle.rotors) if r.propeller.model == "quadratic"]
    without = [i + 1 for i in quadratic if i not in momentum]
    if momentum:
        props = [vehicle.rotors[i].propeller for i in sorted(momentum)]
        diameters = sorted({p.diameter for p in props})
        densities = sorted({p.air_density for p in props})
        line = (
            f"rotor power: momentum theory outside hover (Glauert), diameter "
            f"{', '.join(f'{d:.4g}' for d in diameters)} m, air density "
            f"{', '.join(f'{r:.4g}' for r in densities)} kg/m^3"
        )
        if without:
            line += f"; rotors {without} have no diameter"
        return line
    if without:
        return (
            "rotor power: no propeller diameter, so the torque is k_torque Omega^2 in every "
            "flight state (climb and forward flight cost no extra power); give `diameter` "
            "(m) in [propeller] for momentum theory"
        )
    return "rotor power: blade-element/momentum propellers"


def _merit_line(model) -> str:
    """The model's hover figure of merit, or why it has none."""
    import numpy as np

    from rotoropt.analysis._figure_of_merit import figure_of_merit

    merit = figure_of_merit(model)
    if np.all(np.isnan(merit)):
        return (
            "figure of merit: n/a (no rotor diameter: the quadratic model kT Omega^2, "
            "kQ Omega^2 has no disc area; give `diameter` (m) in [propeller])"
        )
    values = ", ".join("n/a" if np.isnan(m) else f"{m:.3f}" for m in merit)
    if np.allclose(merit, merit[0], rtol=1e-9):
        values = f"{merit[0]:.3f} on every rotor"
    losses = {
        rotor.propeller.geometry.tip_loss
        for rotor in model.vehicle.rotors
        if rotor.propeller.model == "bemt"
    }
    tip = {frozenset({True}): "with", frozenset({False}): "without"}.get(frozenset(losses), "mixed")
    detail = f" ({tip} Prandtl tip loss)" if losses else " (the k_thrust, k_torque calibration)"
    return f"figure of merit FM = T^1.5 / sqrt(2 rho A) / (Q Omega) at hover: {values}{detail}"


def _simulate(args) -> int:
    from rotoropt._util.output import FIGURE_SUFFIXES, output_file

    if args.plot is not None:
        output_file(args.plot, what="--plot", suffixes=FIGURE_SUFFIXES)
    if args.duration < args.dt:
        raise ValueError(f"--duration {args.duration:g} s is shorter than one --dt {args.dt:g} s")
    import numpy as np

    from rotoropt.analysis._allocation import hover_rotor_speeds
    from rotoropt.model._resolve import as_model
    from rotoropt.model._simulate import simulate
    from rotoropt.physics._frames import wrap_angle
    from rotoropt.physics._rigid_body import ATTITUDE, N_BODY_STATES, POSITION, RATES

    model = as_model(args.vehicle)
    rest = np.zeros(N_BODY_STATES)
    vehicle = model.vehicle
    omega = hover_rotor_speeds(model)
    perturbed = omega.copy()
    perturbed[0] *= 1 + args.perturbation
    if args.motors:
        _, _, _, torque = model.wrench(rest, omega, np.zeros(3))
        hold = np.asarray(model.hold_voltage(omega, torque)).ravel()
        bumped_load = model.wrench(rest, perturbed, np.zeros(3))[3]
        bumped = np.asarray(model.hold_voltage(perturbed, bumped_load)).ravel()
        x0 = np.concatenate([rest, omega])
        result = simulate(model, x0, bumped, duration=args.duration, dt=args.dt, motors=True)
        print(
            f"{vehicle.name}: hover voltages {np.round(hold, 3).tolist()} V; "
            f"rotor 1 voltage set for {args.perturbation:+.1%} speed"
        )
    else:
        result = simulate(model, rest, perturbed, duration=args.duration, dt=args.dt)
        print(
            f"{vehicle.name}: hover speeds {np.round(omega, 1).tolist()} rad/s; "
            f"rotor 1 {args.perturbation:+.1%}"
        )
    final = result.final_state
    attitude = np.degrees(wrap_angle(final[ATTITUDE]))
    print(
        f"after {result.time[-1]:.3g} s: position {np.round(final[POSITION], 4).tolist()} m, "
        f"attitude (phi, theta, psi) {np.round(attitude, 3).tolist()} deg, "
        f"rates {np.round(final[RATES], 4).tolist()} rad/s"
    )
    if args.plot is not None:
        from rotoropt.plotting._figures import plot_open_loop

        plot_open_loop(
            result,
            title=f"{vehicle.name}: open loop, rotor 1 {args.perturbation:+.1%}",
            path=args.plot,
        )
        print(f"figure written to {args.plot}")
    return 0
