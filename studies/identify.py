"""Study: identify a preset from its own flight with sensor noise and turbulence.

    python studies/identify.py [--full] [--out DIR]

Flies the hummingbird preset (as shipped, drag included) along the multisine excitation
of :func:`rotoropt.identification.excitation` through a mean wind with Dryden
turbulence, the PID seeing noisy states; logs it at 100 Hz as a logger would (states
sampled with white sensor noise added, rotor speeds as interval means), predicts the
standard errors before flying (Fisher information), fits kT, kQ and the inertia
diagonal from a start 5-10 % off, and compares the fit with the truth. Writes
``identification.md``, ``identification.json`` and ``figures/identification_residuals.png``
to ``--out``. The short setting (10 s, default) writes to ``./identification-short`` and
runs in CI; ``--full`` flies 60 s and writes the published ``docs/`` page, with the fit's
wall time (the issue's budget: a 60 s log at 100 Hz in < 30 s).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

import rotoropt
from rotoropt import identification as ident
from rotoropt._output import atomic_write_text, study_folder

SHORT_OUT = "identification-short"
VEHICLE = "hummingbird"
FIT = ("k_thrust", "k_torque", "inertia")
NOISE = rotoropt.SensorNoise(position=0.01, velocity=0.02, attitude=0.005, rates=0.01)
Z95 = 1.959963984540054


def progress(message: str) -> None:
    print(f"[identify] {message}", file=sys.stderr, flush=True)


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def perturbed(vehicle: rotoropt.Vehicle) -> rotoropt.Vehicle:
    """kT +5 %, kQ -5 %, inertia diagonal -10 %: the fit's starting guess."""
    rotors = tuple(
        dataclasses.replace(
            r,
            propeller=dataclasses.replace(
                r.propeller,
                k_thrust=1.05 * r.propeller.k_thrust,
                k_torque=0.95 * r.propeller.k_torque,
            ),
        )  # fmt: skip
        for r in vehicle.rotors
    )
    inertia = tuple(tuple(0.9 * v for v in row) for row in vehicle.inertia)
    return vehicle.replace(rotors=rotors, inertia=inertia)


def truth(vehicle: rotoropt.Vehicle) -> np.ndarray:
    return np.array(
        [vehicle.rotors[0].propeller.k_thrust, vehicle.rotors[0].propeller.k_torque,
         *np.diag(vehicle.inertia_matrix)]
    )  # fmt: skip


def run(duration: float, seed: int = 3) -> tuple[dict, object]:
    vehicle = rotoropt.load_vehicle(VEHICLE)
    reference = ident.excitation(vehicle, duration=duration)
    progress(f"expected errors of a {duration:g} s excitation flight (Fisher information)")
    expected = ident.expected_errors(vehicle, reference, FIT, duration=duration, noise=NOISE)
    disturbances = rotoropt.Disturbances(
        wind=(2.0, 0.0, 0.0), turbulence=rotoropt.Turbulence(sigma=0.5), noise=NOISE, seed=seed
    )
    progress("flying")
    flight = rotoropt.fly(vehicle, reference, duration=duration, disturbances=disturbances)
    log = ident.log_from_flight(flight, rate=100.0, source=f"{VEHICLE} excitation flight")
    rng = np.random.default_rng(seed + 1)
    state = log.state + rng.normal(size=log.state.shape) * NOISE.std
    log = ident.FlightLog(log.time, state, log.rotor_speed, None, log.source)
    progress(f"fitting {', '.join(FIT)} to {log.time.size} samples")
    start = time.perf_counter()
    result = ident.identify(perturbed(vehicle), log, FIT)
    wall = time.perf_counter() - start
    true = truth(vehicle)
    rows = []
    for j, name in enumerate(result.names):
        low, high = result.interval()[j]
        rows.append(
            {
                "parameter": name,
                "true": float(true[j]),
                "start": float(result.nominal[j]),
                "fitted": float(result.value[j]),
                "error_percent": float(100 * (result.value[j] / true[j] - 1)),
                "ci95_half_percent": float(100 * Z95 * result.std_error[j] / result.value[j]),
                "gauss_newton_ci95_half_percent": float(
                    100 * Z95 * result.gauss_newton_std_error[j] / result.value[j]
                ),
                "expected_ci95_half_percent": float(100 * Z95 * expected[name] / true[j]),
                "true_inside_ci95": bool(low <= true[j] <= high),
            }
        )
    summary = {
        "vehicle": VEHICLE,
        "duration_s": duration,
        "samples": int(log.time.size),
        "rate_hz": 100.0,
        "fit_wall_time_s": wall,
        "cpu": cpu_name(),
        "cpus": os.cpu_count(),
        "load_average_1min": os.getloadavg()[0],
        "passes": result.passes,
        "iterations": result.iterations,
        "message": result.message,
        "identifiability": result.identifiability.summary(),
        "residual_rms": result.rms,
        "noise_std": NOISE.std.tolist(),
        "parameters": rows,
    }
    return summary, result


def page(summary: dict) -> str:
    rows = "\n".join(
        f"| {r['parameter']} | {r['true']:.5g} | {r['fitted']:.5g} | {r['error_percent']:+.2f} | "
        f"{r['ci95_half_percent']:.2f} | {r['gauss_newton_ci95_half_percent']:.2f} | "
        f"{r['expected_ci95_half_percent']:.2f} | {'yes' if r['true_inside_ci95'] else 'NO'} |"
        for r in summary["parameters"]
    )
    rms = ", ".join(f"{k} {v:.3g}" for k, v in summary["residual_rms"].items())
    return f"""# Identifying a preset from its own flight (generated by studies/identify.py)

Vehicle `{summary["vehicle"]}` as shipped (drag included), {summary["duration_s"]:g} s along
`rotoropt.identification.excitation` (20 deg tilt limit), mean wind 2 m/s north with Dryden
turbulence sigma 0.5 m/s, the PID fed noisy states; logged at {summary["rate_hz"]:g} Hz
({summary["samples"]} samples) with white sensor noise (std {summary["noise_std"][0]} m,
{summary["noise_std"][3]} m/s, {summary["noise_std"][6]} rad, {summary["noise_std"][9]} rad/s)
and rotor speeds as interval means. Start: kT +5 %, kQ -5 %, inertia -10 %.

| parameter | true | fitted | error % | 95 % half-width %: robust | Gauss-Newton | expected \
before flying | true inside 95 %? |
|---|---|---|---|---|---|---|---|
{rows}

Identifiability: {summary["identifiability"]}.
Residual RMS (SI): {rms}.

Fit: {summary["passes"]} passes, {summary["iterations"]} Levenberg-Marquardt iterations,
{summary["fit_wall_time_s"]:.1f} s wall time on {summary["cpus"]} x {summary["cpu"]} (1-min
load average {summary["load_average_1min"]:.1f}; the machine is shared, so this is an upper
figure), including the one-off C compilation of the step Jacobian when it is not cached.
"""


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--full", action="store_true", help="60 s flight, writes docs/")
    parser.add_argument("--out", help="output folder")
    args = parser.parse_args(argv)
    folder = study_folder(args.out, args.full, SHORT_OUT)
    summary, result = run(60.0 if args.full else 10.0)
    (folder / "figures").mkdir(parents=True, exist_ok=True)
    name = "identification.md" if not args.full else "identification-results.md"
    atomic_write_text(folder / name, page(summary))
    atomic_write_text(folder / "identification.json", json.dumps(summary, indent=2) + "\n")
    result.plot(folder / "figures" / "identification_residuals.png")
    progress(f"wrote {folder / name}")
    for row in summary["parameters"]:
        progress(
            f"{row['parameter']}: error {row['error_percent']:+.2f} %, 95 % +-"
            f"{row['ci95_half_percent']:.2f} %, inside {row['true_inside_ci95']}"
        )
    return 0 if all(math.isfinite(r["fitted"]) for r in summary["parameters"]) else 1


if __name__ == "__main__":
    sys.exit(main())
