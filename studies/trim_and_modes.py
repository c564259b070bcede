"""Study: hover trim of every preset, forward-flight power, poles, and hexacopter failures.

    python studies/trim_and_modes.py [--full] [--out DIR]

Writes ``trim_and_modes.md`` and ``trim_and_modes.json`` to ``--out`` and two figures
to ``--out/figures``: ``trim_forward_power.png`` (electrical and shaft power against
airspeed and climb rate of the hummingbird, the preset with drag) and
``trim_pole_map.png`` (poles of every preset at hover with motor dynamics). The short
setting (default) runs in seconds and in CI and writes to ``./trim-and-modes-short``;
``--full`` uses a fine speed grid, times each trim over many repeats and writes the
published ``docs/`` pages (as does an explicit ``--out docs``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

import rotoropt
from rotoropt.files import atomic_write_text, study_folder

SHORT_OUT = "trim-and-modes-short"

PPNNPN_SPINS = (1, 1, -1, -1, 1, -1)  # rotors in increasing arm angle, P = clockwise


def progress(message: str) -> None:
    print(f"[trim_and_modes] {message}", file=sys.stderr, flush=True)


def cold_trim_time(vehicle: rotoropt.Vehicle, repeats: int) -> tuple[float, float, int]:
    """Median wall time (s) of building the model and of a cold trim (new Trimmer), and
    the Newton iterations of the hover."""
    build, cold = [], []
    iterations = 0
    for _ in range(repeats):
        start = time.perf_counter()
        model = rotoropt.Model(vehicle)
        middle = time.perf_counter()
        point = rotoropt.trim(model)
        end = time.perf_counter()
        build.append(middle - start)
        cold.append(end - middle)
        iterations = point.iterations
    return statistics.median(build), statistics.median(cold), iterations


def hover_table(repeats: int) -> list[dict]:
    rows = []
    for name in rotoropt.preset_names():
        vehicle = rotoropt.load_vehicle(name)
        model = rotoropt.Model(vehicle)
        point = rotoropt.trim(model)
        b_f, f_max = rotoropt.analysis.thrust_allocation(model)
        build, cold, iterations = cold_trim_time(vehicle, repeats)
        system = rotoropt.linearize(model, point, inputs="voltage")
        rows.append(
            {
                "vehicle": name,
                "rotors": model.n_rotors,
                "mass": vehicle.mass,
                "rotor_speed": float(point.rotor_speed.mean()),
                "voltage": float(point.voltage.mean()),
                "current": float(point.current.mean()),
                "power": point.power,
                "thrust_margin": float(f_max.sum() / vehicle.weight),
                "residual": point.residual,
                "solver": point.solver,
                "iterations": iterations,
                "model_build_ms": 1e3 * build,
                "cold_trim_ms": 1e3 * cold,
                "motor_time_constant_ms": float(
                    1e3 * rotoropt.analysis.motor_time_constants(system).mean()
                ),
                "acai": rotoropt.analysis.acai(model),
                "controllability_margin": rotoropt.analysis.controllability(system).margin,
                "poles": [[e.real, e.imag] for e in np.linalg.eigvals(np.asarray(system.A))],
            }
        )
        progress(f"hover {name}: {point.power:.1f} W, cold trim {1e3 * cold:.2f} ms")
    return rows


def _without_diameter(vehicle: rotoropt.Vehicle) -> rotoropt.Vehicle:
    """The torque model before issue 12: k_torque Omega^2 in every flight state."""
    props = [dataclasses.replace(r.propeller, diameter=None) for r in vehicle.rotors]
    rotors = tuple(
        dataclasses.replace(r, propeller=p) for r, p in zip(vehicle.rotors, props, strict=True)
    )
    return vehicle.replace(rotors=rotors)


def shaft_power(model: rotoropt.Model, point) -> dict:
    """Rotor shaft power of a trim and its momentum-theory parts (W), from the model's
    Functions: shaft = sum Q_i Omega_i = profile + induced + axial, where profile =
    sum (k_Q Omega^3 - T v_h) (the hover calibration less ideal induced power), induced =
    sum T v_i and axial = sum T v_perp; drag = -F_drag . v_air (body drag + H-force)."""
    x, omega = point.state, point.rotor_speed
    force, _, thrust, torque = (np.asarray(a, float).ravel() for a in model.wrench(x, omega, 0))
    induced, hover, axial = (np.asarray(a, float).ravel() for a in model.inflow(x, omega, 0))
    drag = force + np.array([0.0, 0.0, thrust.sum()])  # thrust acts along -b3
    return {
        "shaft": float(torque @ omega),
        "profile": float(model.k_torque @ omega**3 - thrust @ hover),
        "induced": float(thrust @ induced),
        "axial": float(thrust @ axial),
        "drag": float(-drag @ x[3:6]),
    }


def sweep(vehicle: rotoropt.Vehicle, conditions: list[dict]) -> list[dict]:
    """Trims of ``vehicle`` over flight conditions, with the power before issue 12."""
    model = rotoropt.Model(vehicle)
    before = rotoropt.analysis.Trimmer(rotoropt.Model(_without_diameter(vehicle)))
    trimmer = rotoropt.analysis.Trimmer(model)
    rows = []
    for condition in conditions:
        point = trimmer.solve(rotoropt.analysis.FlightCondition(**condition))
        rows.append(
            {
                **condition,
                "power": point.power,
                "power_kq_only": before.solve(rotoropt.analysis.FlightCondition(**condition)).power,
                "pitch_deg": math.degrees(point.pitch),
                "thrust": point.total_thrust,
                "rotor_speed": float(point.rotor_speed.mean()),
                **{f"{k}_power": v for k, v in shaft_power(model, point).items()},
            }
        )
    return rows


def forward_sweep(speeds: np.ndarray) -> list[dict]:
    rows = sweep(rotoropt.load_vehicle("hummingbird"), [{"forward": float(v)} for v in speeds])
    progress(f"forward flight: {len(rows)} airspeeds up to {speeds[-1]:g} m/s")
    return rows


def climb_sweep(rates: np.ndarray) -> list[dict]:
    vehicle = rotoropt.load_vehicle("hummingbird")
    rows = sweep(vehicle, [{"climb": float(v)} for v in rates])
    # Ideal momentum theory per rotor, dP = T (v_c/2 + sqrt(v_c^2/4 + v_h^2) - v_h), at the
    # hover thrust and v_h, for comparison (the trim's thrust also carries body drag).
    diameter = vehicle.rotors[0].propeller.diameter
    thrust = vehicle.weight / vehicle.n_rotors
    v_h = math.sqrt(thrust / (2 * 1.225 * math.pi * diameter**2 / 4))
    for row in rows:
        v_c = row["climb"]
        ideal = thrust * (v_c / 2 + math.sqrt(v_c**2 / 4 + v_h**2) - v_h)
        row["ideal_extra_shaft_power"] = vehicle.n_rotors * ideal
        row["extra_shaft_power"] = row["shaft_power"] - rows[0]["shaft_power"]
    progress(f"climb: {len(rows)} climb rates up to {rates[-1]:g} m/s")
    return rows


def failure_tables() -> dict:
    preset = rotoropt.load_vehicle("hexacopter")
    ppnnpn = preset.replace(
        name="hexacopter-ppnnpn",
        rotors=tuple(
            dataclasses.replace(r, spin=s) for r, s in zip(preset.rotors, PPNNPN_SPINS, strict=True)
        ),
    )
    tables = {}
    for label, vehicle in (("PNPNPN", preset), ("PPNNPN", ppnnpn)):
        model = rotoropt.Model(vehicle)
        tables[label] = {
            "healthy": rotoropt.analysis.acai(model),
            "failures": [row.to_dict() for row in rotoropt.analysis.failure_analysis(model)],
        }
        progress(f"failures {label}: healthy ACAI {tables[label]['healthy']:.4f}")
    return tables


def power_figure(forward: list[dict], climb: list[dict], path: Path) -> None:
    fig = Figure(figsize=(10, 7.5), layout="constrained")
    (ax, ax2), (ax3, ax4) = fig.subplots(2, 2)
    speed = [r["forward"] for r in forward]
    ax.plot(speed, [r["power"] for r in forward], "o-", ms=3, label="momentum theory (now)")
    ax.plot(speed, [r["power_kq_only"] for r in forward], "s--", ms=3, label="k_Q Omega^2 only")
    ax.set(xlabel="airspeed (m/s)", ylabel="electrical power (W)", title="level flight")
    ax.legend(loc="upper left")
    for key, style in (("shaft", "k-"), ("profile", "C2-"), ("induced", "C0-"), ("axial", "C3-")):
        ax2.plot(speed, [r[f"{key}_power"] for r in forward], style, label=key)
    ax2.plot(speed, [r["drag_power"] for r in forward], "C3:", lw=3, label="drag x speed")
    ax2.set(xlabel="airspeed (m/s)", ylabel="rotor shaft power (W)", title="shaft power parts")
    ax2.legend(loc="upper left")
    ax3.plot(speed, [r["pitch_deg"] for r in forward], "o-", ms=3, color="C1")
    ax3.set(xlabel="airspeed (m/s)", ylabel="trim pitch (deg)", title="level flight")
    rate = [r["climb"] for r in climb]
    ax4.plot(rate, [r["extra_shaft_power"] for r in climb], "o-", label="model, shaft")
    ax4.plot(rate, [r["ideal_extra_shaft_power"] for r in climb], "k--", label="ideal, hover T")
    ax4.plot(rate, [r["power"] - climb[0]["power"] for r in climb], "^-", label="model, electrical")
    ax4.plot(
        rate, [r["power_kq_only"] - climb[0]["power_kq_only"] for r in climb], "s:",
        label="k_Q Omega^2 only, electrical",
    )  # fmt: skip
    ax4.set(xlabel="climb rate (m/s)", ylabel="power above hover (W)", title="vertical climb")
    ax4.legend(loc="upper left")
    for a in (ax, ax2, ax3, ax4):
        a.grid(True, alpha=0.3)
    fig.suptitle("hummingbird (body drag + rotor H-force), trimmed")
    fig.savefig(path, dpi=110)


def pole_figure(hover: list[dict], path: Path) -> None:
    fig = Figure(figsize=(7, 4.5), layout="constrained")
    ax = fig.subplots()
    for k, row in enumerate(hover):
        poles = np.array(row["poles"])
        ax.plot(poles[:, 0], poles[:, 1], "x", color=f"C{k}", label=row["vehicle"], ms=8)
    ax.set_xscale("symlog", linthresh=0.1)
    ax.axvline(0, color="k", lw=0.5)
    ax.set_xlabel("Re (1/s)")
    ax.set_ylabel("Im (rad/s)")
    ax.set_title("poles at hover with motor dynamics (voltage inputs)")
    ax.legend(loc="best")
    ax.grid(True, alpha=0.3)
    fig.savefig(path, dpi=110)


def markdown(result: dict) -> str:
    lines = [
        "# Trim and modes study",
        "",
        f"Generated by `python studies/trim_and_modes.py{' --full' if result['full'] else ''}`"
        " (see docs/trim-and-linearisation.md). SI units; means over the rotors.",
        "",
        "## Hover, every preset",
        "",
        "| vehicle | rotors | Omega (rad/s) | voltage (V) | current (A) | power (W) | "
        "thrust margin T_max/W | tau_motor (ms) | ACAI | solver (iterations) | "
        "cold trim (ms) | model build (ms) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in result["hover"]:
        lines.append(
            f"| {r['vehicle']} | {r['rotors']} | {r['rotor_speed']:.1f} | {r['voltage']:.2f} | "
            f"{r['current']:.2f} | {r['power']:.1f} | {r['thrust_margin']:.2f} | "
            f"{r['motor_time_constant_ms']:.1f} | {r['acai']:.4f} | {r['solver']} "
            f"({r['iterations']}) | {r['cold_trim_ms']:.2f} | {r['model_build_ms']:.1f} |"
        )
    lines += [
        "",
        "Cold trim: a new `Trimmer` (problem built) and one solve, median of "
        f"{result['repeats']} runs; the model build is separate.",
        "",
        "## Forward flight and climb, hummingbird",
        "",
        "Rotor torque by momentum theory around the hover calibration (docs/model.md, "
        "section 4): shaft power = profile + induced + axial, where profile = "
        "sum(k_Q Omega^3 - T v_h), induced = sum T v_i, axial = sum T v_perp; in level flight "
        "axial equals drag x speed (body drag and rotor H-force). *before* = the same trim "
        "with torque k_Q Omega^2 in every state (the model before issue 12).",
        "",
        "![power against airspeed](figures/trim_forward_power.png)",
        "",
        "| airspeed (m/s) | power (W) | before (W) | pitch (deg) | total thrust (N) | "
        "shaft (W) | profile (W) | induced (W) | axial = drag x speed (W) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    step = max(1, len(result["forward"]) // 12)
    for r in result["forward"][::step]:
        lines.append(
            f"| {r['forward']:.1f} | {r['power']:.2f} | {r['power_kq_only']:.2f} | "
            f"{r['pitch_deg']:.2f} | {r['thrust']:.3f} | {r['shaft_power']:.2f} | "
            f"{r['profile_power']:.2f} | {r['induced_power']:.2f} | {r['axial_power']:.2f} |"
        )
    lines += [
        "",
        "| climb rate (m/s) | power (W) | before (W) | shaft above hover (W) | "
        "ideal momentum theory at hover thrust (W) |",
        "|---|---|---|---|---|",
    ]
    for r in result["climb"]:
        lines.append(
            f"| {r['climb']:.1f} | {r['power']:.2f} | {r['power_kq_only']:.2f} | "
            f"{r['extra_shaft_power']:.2f} | {r['ideal_extra_shaft_power']:.2f} |"
        )
    lines += ["", "## Poles at hover", "", "![pole map](figures/trim_pole_map.png)", ""]
    lines += ["## Hexacopter rotor failures (ACAI, Du et al. 2015)", ""]
    for label, table in result["failures"].items():
        lines += [
            f"**{label}**: healthy ACAI {table['healthy']:.4f} (N, N m).",
            "",
            "| failed rotor | ACAI | controllable | can hover | hover power (W) |",
            "|---|---|---|---|---|",
        ]
        for row in table["failures"]:
            power = "-" if row["power"] is None else f"{row['power']:.1f}"
            lines.append(
                f"| {row['rotor']} | {row['acai']:+.4f} | {'yes' if row['controllable'] else 'no'}"
                f" | {'yes' if row['can_hover'] else 'no'} | {power} |"
            )
        lines.append("")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--full", action="store_true", help="fine grid and timing repeats")
    parser.add_argument(
        "--out", default=None, help=f"output folder (default: docs with --full, else ./{SHORT_OUT})"
    )
    args = parser.parse_args(argv)
    out = study_folder(args.out, args.full, SHORT_OUT)
    figures = out / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    repeats = 21 if args.full else 3
    speeds = np.arange(0.0, 25.01, 0.5) if args.full else np.arange(0.0, 20.01, 5.0)
    rates = np.arange(0.0, 5.01, 0.5) if args.full else np.array([0.0, 2.0, 4.0])
    progress(f"{'full' if args.full else 'short'} setting, output in {out}")
    result = {
        "full": args.full,
        "repeats": repeats,
        "hover": hover_table(repeats),
        "forward": forward_sweep(speeds),
        "climb": climb_sweep(rates),
        "failures": failure_tables(),
    }
    power_figure(result["forward"], result["climb"], figures / "trim_forward_power.png")
    pole_figure(result["hover"], figures / "trim_pole_map.png")
    atomic_write_text(out / "trim_and_modes.json", json.dumps(result, indent=1))
    atomic_write_text(out / "trim_and_modes.md", markdown(result) + "\n")
    progress(f"wrote {out / 'trim_and_modes.md'}, {out / 'trim_and_modes.json'}, {figures}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
