"""Study: identify a preset from its own flight with sensor noise and turbulence.

    python studies/identify.py [--full] [--out DIR]

Flies the hummingbird preset (as shipped, drag included) along the multisine excitation
of :func:`rotoropt.identification.excitation` through a mean wind with Dryden
turbulence, the PID seeing noisy states; logs it at 100 Hz as a logger would (states
sampled with white sensor noise added, rotor speeds as interval means with their
variances and instants), predicts the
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
from rotoropt._util.output import atomic_write_text, study_folder

SHORT_OUT = "identification-short"
VEHICLE = "hummingbird"
FIT = ("k_thrust", "k_torque", "inertia")
FIT_NAMES = ("k_thrust", "k_torque", "I_xx", "I_yy", "I_zz")
#: More flights of the --full setting, other turbulence and noise: how often the 95 %
#: intervals cover the truth (seed 3 is the table's flight).
COVERAGE_SEEDS = (3, 4, 5, 6, 7, 8)
NOISE = rotoropt.disturbances.SensorNoise(position=0.01, velocity=0.02, attitude=0.005, rates=0.01)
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


def run(duration: float, seed: int = 3, expected: bool = True) -> tuple[dict, object]:
    vehicle = rotoropt.load_vehicle(VEHICLE)
    reference = ident.excitation(vehicle, duration=duration)
    if expected:
        progress(f"expected errors of a {duration:g} s excitation flight (Fisher information)")
        expected = ident.expected_errors(vehicle, reference, FIT, duration=duration, noise=NOISE)
    else:
        expected = dict.fromkeys(FIT_NAMES, math.nan)
    disturbances = rotoropt.disturbances.Disturbances(
        wind=(2.0, 0.0, 0.0),
        turbulence=rotoropt.disturbances.Turbulence(sigma=0.5),
        noise=NOISE,
        seed=seed,
    )
    progress(f"flying (seed {seed})")
    flight = rotoropt.fly(vehicle, reference, duration=duration, disturbances=disturbances)
    log = ident.log_from_flight(flight, rate=100.0, source=f"{VEHICLE} excitation flight")
    rng = np.random.default_rng(seed + 1)
    state = log.state + rng.normal(size=log.state.shape) * NOISE.std
    log = dataclasses.replace(log, state=state, voltage=None)
    progress(f"fitting {', '.join(FIT)} to {log.time.size} samples")
    start, cpu = time.perf_counter(), time.process_time()
    result = ident.identify(perturbed(vehicle), log, FIT)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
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
        "fit_cpu_time_s": cpu,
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


GUIDE = """# System identification: fitting a vehicle to flight logs

`rotoropt.identify(vehicle, log, fit=[...])` (and `rotoropt identify VEHICLE LOG`) fits the
parameters named in `fit` to a flight log, on the vehicle's own symbolic model: the
parametric Functions `Model.dynamics_param` (with the rotors' acceleration reaction) and
`Model.dynamics_motors_param`, differentiated exactly by CasADi. No second copy of the
physics exists. Every parameter not in `fit` is known and stays fixed.

## Method

* **Multiple shooting.** The log is cut into segments (0.25 s by default). Each segment
  starts from its own free state, which also holds a constant wind (NED, m/s), and is
  integrated by RK4 at the log's sample interval through the model at the trial
  parameters. The residual is logged minus predicted, each signal weighted by its own
  noise level. Free segment starts let an open-loop unstable airframe in turbulence be
  fitted: a single trajectory over a whole log (`continuity=True`, Bock's form) would
  diverge from the data within seconds.
* **Solver.** Levenberg-Marquardt on the exact Jacobians: the model's step Jacobian
  (compiled to C when a compiler is present; one library per vehicle and sample interval
  serves every fit set and starting value, the fitted entries of the parameters being its
  inputs) is chained along each segment, and the
  segment starts are eliminated segment by segment (Bock's condensing), so each
  iteration solves one small system in the parameters. ipopt on the same problem (every
  sample's state a variable, each step a constraint) was tried first: building its exact
  Hessian of the Lagrangian through `map` took 12 s and one Jacobian evaluation 1.3 s for a
  10 s log on this machine, far from the 30 s budget of a 60 s log.
* **Weights.** The first pass uses nominal sensor noise levels; each later pass weights
  every signal by the spread of its own residuals, until they agree within a factor 1.5.
* **Uncertainty.** The Gauss-Newton information `F = sum_k J_k^T (I - P_k) J_k` (the
  segment starts projected out). The reported standard errors are the robust sandwich
  `F^-1 B F^-1`, `B` the Newey-West covariance of the segments' scores (Bartlett weights
  over `floor(4 (K/100)^(2/9))` neighbouring segments, 4 for a 60 s log): equal to the
  Gauss-Newton errors for white residuals, wider where unmodelled effects correlate the
  residuals within and across segments. A prior enters `B` as it enters `F`, so a
  parameter only its prior sees keeps the prior's standard deviation. Both errors are
  reported (`std_error`, `gauss_newton_std_error`); parameters left on a bound are named
  (`at_bound`). The sandwich covers noise and correlation, not bias: an effect the log
  cannot carry (below) moves the estimate by the same amount in every flight.
* **Identifiability.** Rank and condition of the sensitivity matrix in relative units
  (`sqrt(F)`), the parameters in each blind direction named, and pairs correlated beyond
  0.95. Scaling mass, kT, kQ, the inertia and the rotor inertia together is an exact blind
  direction of a vehicle without drag or momentum torque (F/m and M/I do not change);
  the test suite checks that the report names it.

## Fittable parameters

`k_thrust`, `k_torque`, `k_e`, `resistance`, `k_df`, `rotor_inertia` (shared by all rotors;
`NAME[i]` for rotor i alone, from 0; `NAME[:]` for every rotor separately), `inertia`
(`I_xx, I_yy, I_zz`), `inertia_products`, `mass`, `drag` (`drag_x, drag_y, drag_z`),
`rotor_drag`. Optional `priors={name: (mean, std)}` and `bounds={name: (lo, hi)}` (SI).
Motor constants need logged voltages (`motors=True`).

## Logs

* rotoropt's CSV (`rotoropt fly --csv`, `FlightResult.to_csv`).
* Any CSV through a small TOML mapping beside it (or passed itself):

  ```toml
  csv = "flight.csv"        # relative to this file
  rotors = 4
  speeds = "held"           # rotor speeds held over intervals (ESC telemetry) or "instants"
  [columns]                 # rotoropt signal = CSV column; unmapped signals are missing
  time = "t_ms"
  x = "north"  # ... y, z, u, v, w, phi, theta, psi, p, q, r, Omega_1.., v_1..
  [units]                   # per signal, per group (position, velocity, attitude, rates),
  time = "ms"               # or per rotor signal (Omega, v): a unit name or a scale to SI
  attitude = "deg"
  Omega = "rpm"
  ```

  A mapped CSV must already be in NED/FRD with ZYX Euler angles.
* PX4 ULog (`pip install 'rotoropt[ulog]'`, pyulog): `vehicle_attitude` (quaternion
  FRD -> NED, to ZYX Euler), `vehicle_angular_velocity` (FRD rates), `vehicle_local_position`
  (NED position; velocity rotated into body axes), `esc_status` (rpm), `actuator_outputs`
  (PWM, turned into voltages when `v_max` is given). Topics at different rates are
  aligned on one grid (`resample`): states interpolated, rotor speeds and voltages
  averaged over each interval.
* Missing signals are allowed (a NaN column). Without rotor speeds the logged voltages
  drive the motor model and the speeds become estimated states.

**Rotor speeds are interval means** (as ESC telemetry counts commutations over an
interval). Instantaneous samples of a speed loop's ripple alias: at 100 Hz, sampled speeds
of a rotoropt flight biased the fitted inertia by 4 %. A simulator's speeds are states at
instants, so `log_from_flight` and rotoropt's CSV (resampled: `rate=`, `--rate`) average
them as a continuous signal (the integral of their linear interpolant); averaging them as
held values instead shifts them by half a physics step and left 4 times the roll and pitch
rate residual of a noiseless fit. Voltages averaged over an interval misstate a motor
whose speed loop is faster than the log: fit motor constants from logs well above the
speed loop's bandwidth.

**What a simulator's log carries besides.** Resampled from speeds at instants
(`log_from_flight`; rotoropt's CSV, or a mapped CSV with `speeds = "instants"`, read with
a `rate` or `--rate`, or at an uneven rate), a log holds two more rotor signals that
interval means cannot carry:

* *Each speed at the sample instants* (`FlightLog.rotor_speed_instant`). The rotors'
  angular momentum follows the speed at each instant, and the yaw rate with it through
  the rotor inertia. Inside each interval the fit's speed is then the quadratic with the
  logged mean through the two instants' speeds, so the rotor inertia's reaction over an
  interval is exact. Without the instants it is the cubic spline through the rotors'
  turns (the integral of the means): a C1 quadratic in each interval with the logged mean
  and a continuous acceleration. When the controller answers sensor noise and turbulence
  at 1 kHz, the instantaneous speeds jitter about any smooth curve through the means: on
  the study's turbulent flight (seed 3) the spline left a yaw-rate residual of 0.036
  rad/s, 3.6 times the sensor noise, alternating from sample to sample (lag-1
  autocorrelation -0.3), and I_zz +0.50 % against a +-0.30 % interval; through the
  instants the yaw-rate residual is the noise's (0.0097 rad/s) and I_zz -0.04 %.
* *Each speed's variance over its interval* (`FlightLog.rotor_speed_variance`). Thrust
  and torque go with the square of the speed, and the interval mean square exceeds the
  square of the mean by the variance: by 0.6 % on average in the study's flight. The
  step adds the part the speed profile does not already hold (the logged variance less
  the profile's own, as RK4's Simpson weights see it), `1/2 sum_i excess_i d2f/dOmega_i^2`,
  from four evaluations of the model's own dynamics at the speeds `m + a`, `m + b`,
  `m + c`, `m` weighted `1/2, 1/2, -1/2, -1/2`: `(a, b, c) = (d, -d, 0)` for a positive
  excess and `(d, d, 2 d)` for a negative one, `d = sqrt(|excess|)`. That is exact for the
  quadratic rotor, whose loads are a quadratic in each speed with no cross terms between
  rotors (rotor drag and the rotors' momentum are linear in the speed). Its curvature does
  not depend on the state, so the term is evaluated once per step, at the level hover
  state in still air: the step Jacobian then takes 1.04 times its instructions without
  the term (CasADi's second derivatives of the dynamics inside the step, tried first,
  made the 60 s fit take 138 s). What the hover state leaves out is the change of the
  momentum-theory torque's curvature with airspeed, 2e-4 of the term at 2 m/s. For BEMT
  rotors the four evaluations are a symmetric rule, not exact.

On the study's turbulent flights (below) the two together put 29 of 30 true values
inside their 95 % intervals over seeds 3-8; the instants alone 25 of 30, the variance
alone (with the spline) 18 of 30 (development.md), neither 11 of 30.

**Without them the bias remains.** ESC telemetry, a mapped CSV with held speeds and a
PX4 ULog carry only the interval means: a speed loop that jitters inside an interval
then biases kT and the inertia (0.2-1.2 % high, 11 of 30 intervals covering, on the
study's flights logged that way), and in turbulence the intervals are not a guarantee.
Measured on the study's flight (seed 3, 60 s) and on 20 s variants of it, before the
variance and the instants were carried:

* *Not the wind model.* A wind linear in time over each segment (six nuisance states per
  segment instead of three) left the errors as they were (I_xx +0.42 % both ways), and
  in calm air, with a noise-free controller, the fit was biased nearly as much as in
  turbulence (20 s: kT +1.1 % calm, +1.5 % in turbulence). Segments of 0.1-1 s do not
  remove it either (20 s, turbulence: kT +0.5 to +1.3 %).
* *Not the noise, nor the covariance.* A noiseless log of the calm noise-free flight,
  fitted with the weights of a noisy one, gave kT +1.8 %, kQ -4.0 %, I_zz +2.4 %: a
  deterministic model error that the noise level only weighs (weighted by its own
  residuals the same log gives the truth to 0.13 %). Logged at 400 Hz instead of 100 Hz
  the same errors fell 25-fold (kT +0.07 %). The Newey-West bandwidth (0 to 16
  neighbouring segments) moves the intervals by less than 15 %: the sandwich is not too
  narrow for the scatter, the estimates are shifted.
* *The speeds' variation inside an interval.* Interval root mean squares instead of
  means took I_xx from +0.42 % to -0.19 % and kT from +0.20 % to -0.06 %, but moved a
  noise-free fit's rotor drag from +0.005 % to +1.2 %: the terms linear in the speed want
  the mean. Hence the two signals above, each term of the model fed its own.

In calm air, from a log whose speeds do not jitter inside an interval (the rotorpy log
below), the intervals cover without them.

## Experiment design

`excitation(vehicle, duration=60)` is a multisine reference (Schroeder phases, interleaved
harmonics so that no two axes share a frequency) on north, east, down and yaw around a
hover point, faded in and out, scaled by bisection to the largest amplitude whose demand
stays within a tilt limit (20 deg) and the thrust limit. `expected_errors(vehicle,
reference, fit, duration=..., noise=SensorNoise(...))` flies it on the nominal vehicle and
returns the standard errors from the Fisher information at the true values, before any
real flight. They are the white-noise (Cramer-Rao) bound of that calm flight, whose
controller sees no sensor noise: on the turbulent flight below the fit's robust errors come
out 1.2-1.9 times larger for kT and the inertia (turbulence adds what the model does not
hold), but 0.6 times the expected one for kQ, whose yaw axis the controller answering a
noisy yaw rate excites more than the calm flight does (the likely reason; not measured
apart).

## Validation
"""


TURBULENT = "In a 95 % interval that happens 1 time in 20; the coverage over seeds is below."
CALM = (
    "The rotors' speeds reduced to interval means (see Logs) leave a bias of this size; "
    "rotorpy's own integrator and controller add nothing the fit could absorb."
)


def outside(rows: list[dict], reason: str = TURBULENT) -> str:
    """A sentence naming the estimates whose 95 % interval misses the true value."""
    missed = [r for r in rows if abs(r["error_percent"]) > r["ci95_half_percent"]]
    if not missed:
        return "Every true value lies inside its 95 % interval."
    parts = [
        f"{r['parameter']} (error {r['error_percent']:+.2f} % against +-"
        f"{r['ci95_half_percent']:.2f} %)"
        for r in missed
    ]
    return "Outside its 95 % interval: " + ", ".join(parts) + ". " + reason


def page(summary: dict) -> str:
    rows = "\n".join(
        f"| {r['parameter']} | {r['true']:.5g} | {r['fitted']:.5g} | {r['error_percent']:+.2f} | "
        f"{r['ci95_half_percent']:.2f} | {r['gauss_newton_ci95_half_percent']:.2f} | "
        f"{r['expected_ci95_half_percent']:.2f} | {'yes' if r['true_inside_ci95'] else 'NO'} |"
        for r in summary["parameters"]
    )
    rms = ", ".join(f"{k} {v:.3g}" for k, v in summary["residual_rms"].items())
    setting = " --full" if summary["duration_s"] >= 60 else ""
    return (
        GUIDE
        + f"""
### A preset from its own flight (studies/identify.py{setting})

Vehicle `{summary["vehicle"]}` as shipped (drag included), {summary["duration_s"]:g} s along
`excitation` (20 deg tilt limit), mean wind 2 m/s north with Dryden turbulence sigma
0.5 m/s, the PID fed noisy states; logged at {summary["rate_hz"]:g} Hz ({summary["samples"]}
samples) with white sensor noise (std {summary["noise_std"][0]} m, {summary["noise_std"][3]}
m/s, {summary["noise_std"][6]} rad, {summary["noise_std"][9]} rad/s); rotor speeds as
interval means with their interval variances and their values at the sample instants
(`log_from_flight`). Start: kT +5 %, kQ -5 %, inertia -10 %. Half-widths of the
95 % intervals in % of the value: robust (reported), Gauss-Newton, and expected before
flying.

| parameter | true | fitted | error % | robust | Gauss-Newton | expected | true inside 95 %? |
|---|---|---|---|---|---|---|---|
{rows}

{outside(summary["parameters"])}

Identifiability: {summary["identifiability"]}.
Residual RMS (SI): {rms}.

Fit: {summary["passes"]} pass{"" if summary["passes"] == 1 else "es"}, \
{summary["iterations"]} Levenberg-Marquardt iterations,
{summary["fit_wall_time_s"]:.1f} s wall time ({summary["fit_cpu_time_s"]:.1f} s of CPU time)
on {summary["cpus"]} x {summary["cpu"]} (1-min
load average {summary["load_average_1min"]:.1f} on a machine shared with other jobs),
including the C compilation of the step Jacobian when it is not cached.
"""
        + coverage_page(summary.get("coverage", []))
    )


def coverage_page(runs: list[dict]) -> str:
    """The seeds' errors in units of their 95 % half-widths, and the count inside."""
    if not runs:
        return ""
    names = [r["parameter"] for r in runs[0]["parameters"]]
    lines = [
        f"| {run['seed']} | "
        + " | ".join(
            f"{r['error_percent']:+.2f} / {r['ci95_half_percent']:.2f}" for r in run["parameters"]
        )
        + f" | {sum(r['true_inside_ci95'] for r in run['parameters'])} of {len(names)} |"
        for run in runs
    ]
    inside = sum(r["true_inside_ci95"] for run in runs for r in run["parameters"])
    total = len(runs) * len(names)
    widest = max(r["ci95_half_percent"] for run in runs for r in run["parameters"])
    from scipy.stats import binom

    low = int(binom.ppf(0.025, total, 0.95))
    return f"""
Coverage: the same setting over {len(runs)} turbulence and noise seeds. Each cell is the
error and the robust 95 % half-width, both in % of the true value.

| seed | {" | ".join(names)} | inside |
|---|{"---|" * len(names)}---|
{chr(10).join(lines)}

{inside} of {total} intervals hold the true value; a 95 % interval holds it
{0.95 * total:.1f} times in {total} on average, and {low} or more in 97.5 % of such sets
(binomial). The widest half-width is {widest:.2f} %. The seeds share one excitation and
one start, so their errors are not independent of the excitation's own bias.
"""


ROTORPY_LOG = Path(__file__).parents[1] / "tests" / "data" / "rotorpy_hummingbird.csv"
#: rotorpy 3.0.0 rotorpy/vehicles/hummingbird_params.py: k_eta, k_m, Ixx, Iyy, Izz.
ROTORPY = {"k_thrust": 5.57e-06, "k_torque": 1.36e-07, "I_xx": 3.65e-3, "I_yy": 3.68e-3,
           "I_zz": 7.03e-3}  # fmt: skip


def rotorpy_rows() -> list[dict]:
    """Fit the log rotorpy wrote (tests/data/make_rotorpy_log.py) on rotoropt's
    hummingbird as rotorpy models it (no rotor inertia, no momentum-theory torque), from
    a start 10 % off in kT and the inertia."""
    base = rotoropt.load_vehicle(VEHICLE)
    rotors = tuple(
        dataclasses.replace(
            r,
            propeller=dataclasses.replace(
                r.propeller, diameter=None, k_thrust=1.1 * r.propeller.k_thrust
            ),
        )  # fmt: skip
        for r in base.rotors
    )
    inertia = tuple(tuple(0.9 * v for v in row) for row in base.inertia)
    model = rotoropt.Model(base.replace(rotors=rotors, inertia=inertia), rotor_inertia=False)
    result = ident.identify(None, ident.read_log(ROTORPY_LOG), FIT, model=model)
    return [
        {
            "parameter": name,
            "rotorpy": ROTORPY[name],
            "fitted": float(result.value[j]),
            "error_percent": float(100 * (result.value[j] / ROTORPY[name] - 1)),
            "ci95_half_percent": float(100 * Z95 * result.std_error[j] / result.value[j]),
        }
        for j, name in enumerate(result.names)
    ]


def rotorpy_page(rows: list[dict]) -> str:
    table = "\n".join(
        f"| {r['parameter']} | {r['rotorpy']:.5g} | {r['fitted']:.6g} | "
        f"{r['error_percent']:+.3f} | {r['ci95_half_percent']:.3f} |"
        for r in rows
    )
    return f"""
### A log another simulator wrote: rotorpy 3.0.0

`tests/data/rotorpy_hummingbird.csv` (12 s, 100 Hz) was written by
`tests/data/make_rotorpy_log.py`: rotorpy's own Multirotor (scipy `solve_ivp`), its SE3
controller, its z-up world and FLU body frames and `[i, j, k, w]` quaternions, converted to
NED/FRD and ZYX Euler angles; rotor speeds as 10 ms means of its 1 ms motor states.
rotorpy's translational lift `k_h` and vertical inflow drag `k_z` are switched off there
(rotoropt has neither); its body and rotor drag stay on. Fitted on rotoropt's hummingbird
as rotorpy models it (no rotor inertia, `k_m Omega^2` torque), from a start 10 % off,
against rotorpy's parameter file `rotorpy/vehicles/hummingbird_params.py`:

| parameter | rotorpy file | fitted | error % | 95 % half-width % |
|---|---|---|---|---|
{table}

{outside(rows, CALM)}
"""


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--full", action="store_true", help="60 s flight, writes docs/")
    parser.add_argument("--out", help="output folder")
    args = parser.parse_args(argv)
    folder = study_folder(args.out, args.full, SHORT_OUT)
    summary, result = run(60.0 if args.full else 10.0)
    if args.full:
        summary["coverage"] = [{"seed": 3, "parameters": summary["parameters"]}]
        for seed in COVERAGE_SEEDS[1:]:
            extra, _ = run(60.0, seed=seed, expected=False)
            summary["coverage"].append({"seed": seed, "parameters": extra["parameters"]})
    progress("fitting the rotorpy log")
    summary["rotorpy"] = rotorpy_rows()
    (folder / "figures").mkdir(parents=True, exist_ok=True)
    name = "identification.md"
    atomic_write_text(folder / name, page(summary) + rotorpy_page(summary["rotorpy"]))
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
