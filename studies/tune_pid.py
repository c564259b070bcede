"""Study: tune the cascaded PID of several presets by gradient-based optimisation.

    python studies/tune_pid.py [--full] [--out DIR] [--gains DIR]

The short setting (default) writes to ``./tune-pid-short``; only ``--full`` (or an
explicit ``--out docs``) writes the published ``docs/tune_pid.md``.

For every preset: :func:`rotoropt.tune_pid` (ipopt, CasADi gradients through the
unrolled nonlinear closed loop, Ms <= 1.7 on every loop), then a derivative-free
baseline (scipy Nelder-Mead, and differential evolution on the first preset) on the same
compiled objective and constraints. Writes ``tune_pid.md`` and ``tune_pid.json`` to
``--out``, figures ``figures/tune_<preset>_steps.png`` (steps flown with
:func:`rotoropt.fly`, default against tuned gains) and ``figures/tune_<preset>_bode.png``
(python-control loop frequency responses before and after), and the tuned gains to
``<gains>/<preset>-tuned.toml`` (read by ``rotoropt fly --gains``; default folder
``studies/gains`` with ``--full``, ``<out>/gains`` otherwise).

After tuning, every preset flies off-objective checks with :func:`rotoropt.fly` (1 ms
steps, default against tuned gains): a 1 m circle at 0.2 Hz without drag (5 s ramp, as in
the PID-vs-MPC comparison), a 2 m step, the same circle with drag on a plant 20 % heavier
(``Mismatch(mass_scale=1.2)``), a faster circle (2.6 s), and for the hexacopter a rotor
failure in hover.

The short setting (default, for CI) tunes the Crazyflie on 1 s scenarios with a few
iterations and flies shortened checks; ``--full`` tunes four presets on the 5 s scenarios
(500 Hz).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

import rotoropt
from rotoropt.files import atomic_write_text, study_folder
from rotoropt.pid import loop_responses
from rotoropt.tuning import default_scenarios, tune_derivative_free, tuning_problem

ROOT = Path(__file__).resolve().parents[1]
SHORT_OUT = "tune-pid-short"
DT = 2e-3  # 500 Hz physics, as in the tuning objective
# The tuner's settings: TuningOptions' defaults (what `rotoropt tune` uses) in the full
# setting; 1 s scenarios and 6 iterations in the short one.
FULL = {
    "presets": ("crazyflie", "hummingbird", "racer-5in", "hexacopter"),
    "options": rotoropt.tuning.TuningOptions(dt=DT),
    "nelder_mead": 300,
    "differential_evolution": 800,
    "fly": 5.0,
    "checks": 1.0,
}
SHORT = {
    "presets": ("crazyflie",),
    "options": rotoropt.tuning.TuningOptions(dt=DT, duration=1.0, max_iter=6),
    "nelder_mead": 40,
    "differential_evolution": 0,
    "fly": 2.0,
    "checks": 0.25,
}
# Held-out checks: a tuned flight may be at most this much worse than the default one.
WORSE = 1.10
CENTER = (0.0, 0.0, -1.0)
STEPS = (
    ("north", (1.0, 0.0, 0.0), 0.0),
    ("up", (0.0, 0.0, -1.0), 0.0),
    ("yaw", (0.0, 0.0, 0.0), math.pi / 2),
)


def progress(message: str) -> None:
    print(f"[tune_pid] {message}", file=sys.stderr, flush=True)


def flights(model, gains, duration: float) -> dict:
    """The step flights (``rotoropt.fly``) with these gains: results and metrics."""
    out = {}
    for name, target, yaw in STEPS:
        reference = rotoropt.references.step(target, yaw=yaw, start_yaw=0.0)
        out[name] = rotoropt.fly(model, reference, gains=gains, duration=duration, dt=DT)
    return out


def checks(name: str, scale: float) -> list[tuple]:
    """``(label, vehicle, reference, duration, disturbances, steady_after, judged)``
    off-objective flights, none of them in the objective; ``judged`` is the figure the
    held-out verdict compares (``rmse_mm``, ``steady_rmse_mm`` or ``settling_s``); ``scale``
    shortens them (the short setting). Every flight uses the preset's own aerodynamics but
    the first (the drag-free acceptance circle of the PID-vs-MPC study)."""
    vehicle = rotoropt.load_vehicle(name)
    calm = vehicle.replace(aero=rotoropt.vehicle.Aero())
    heavy = rotoropt.Disturbances(mismatch=rotoropt.disturbances.Mismatch(mass_scale=1.2))
    inertia = rotoropt.Disturbances(mismatch=rotoropt.disturbances.Mismatch(inertia_scale=1.2))
    circle = rotoropt.references.circle(1.0, 5.0, center=CENTER)
    step = rotoropt.references.step((2.0, 0.0, -1.0), start=CENTER)
    # The PID-vs-MPC study's figure-eight: 13.7 m/s^2 sideways at the turns, twice what the
    # 35 deg tilt limit allows.
    eight = rotoropt.references.figure_eight(1.0, 2.4, center=CENTER)
    fast = rotoropt.references.circle(1.0, 2.6, center=CENTER)
    out = [
        ("circle 0.2 Hz, no drag", calm, circle, 15, None, 5, "rmse_mm"),
        ("2 m step", vehicle, step, 6, None, 3, "settling_s"),
        ("circle, mass +20 %", vehicle, circle, 15, heavy, 5, "rmse_mm"),
        ("circle 2.6 s", vehicle, fast, 10.4, None, 2.6, "rmse_mm"),
        ("figure-eight at the tilt limit", vehicle, eight, 9.6, None, 2.4, "rmse_mm"),
        ("2 m step, inertia +20 %", vehicle, step, 6, inertia, 3, "settling_s"),
    ]
    if vehicle.n_rotors > 4:
        fault = rotoropt.Disturbances(faults=(rotoropt.disturbances.RotorFault(0, at=1.0),))
        hold = rotoropt.references.hold(CENTER)
        out.append(("rotor 1 fails at 1 s", vehicle, hold, 6, fault, 1, "steady_rmse_mm"))
    return [(a, b, c, d * scale, e, f * scale, g) for a, b, c, d, e, f, g in out]


def _peak_tilt_deg(flight) -> float:
    """Largest angle (deg) between the body z axis and the vertical over the flight."""
    phi, theta = flight.state[:, 6], flight.state[:, 7]
    return float(np.degrees(np.max(np.arccos(np.clip(np.cos(phi) * np.cos(theta), -1, 1)))))


# Loop groups whose tuned gains a failed check puts back to the defaults, one group at a
# time, to find which one costs the flight (the cause the verdict names).
LOOP_GROUPS = {
    "horizontal position/velocity": ("pos_p", "vel_p", "vel_i", "vel_d"),
    "vertical position/velocity": ("pos_p_z", "vel_p_z", "vel_i_z", "vel_d_z"),
    "attitude/rate": ("att_p", "rate_p", "rate_i", "rate_d"),
}


def _group_names(group: str) -> list[str]:
    """Gain names of a loop group (the horizontal group: x and y, the vertical one: z)."""
    prefixes = LOOP_GROUPS[group]
    names = rotoropt.pid.GAIN_NAMES
    if group.startswith("horizontal"):
        return [n for n in names if n.rsplit("_", 1)[0] in prefixes and n[-2:] in ("_x", "_y")]
    if group.startswith("vertical"):
        return [n for n in names if n in prefixes]
    return [n for n in names if n.rsplit("_", 1)[0] in prefixes]


def _figures(flight, steady: float) -> dict:
    error = flight.position_error
    metrics = flight.metrics()
    return {
        "rmse_mm": 1e3 * metrics.rmse,
        "steady_rmse_mm": 1e3 * float(np.sqrt(np.mean(error[flight.time >= steady] ** 2))),
        "settling_s": metrics.settling_time,
        "saturated": metrics.saturated_fraction,
        "peak_tilt_deg": _peak_tilt_deg(flight),
    }


def _worse(row: dict) -> bool:
    key = row["judged"]
    d, t = row["default"][key], row["tuned"][key]
    if d is None or t is None:
        return t is None and d is not None
    return t > WORSE * d and (key == "settling_s" or t >= 0.1)


def verdict(row: dict) -> str:
    """``ok`` when the tuned figure is within 10 % of the default one (or under 0.1 mm), else
    by how much it is worse and why, measured: the loop group whose tuned gains, put back to
    the defaults, recover the default figure (``row["swaps"]``), with its largest gain
    ratio; else the best of those partial swaps."""
    if not _worse(row):
        return "ok"
    key = row["judged"]
    d, t = row["default"][key], row["tuned"][key]
    head = "tuned never settles" if t is None else f"worse by {100 * (t / d - 1):.0f} %"
    swaps = {g: v for g, v in row.get("swaps", {}).items() if v["value"] is not None}
    if not swaps:
        return head
    group, best = min(swaps.items(), key=lambda item: item[1]["value"])
    ratio = f"{best['gain']} {best['tuned_gain']:.3g} against {best['default_gain']:.3g}"
    if best["value"] <= WORSE * d:
        return (f"{head}: the tuned {group} gains ({ratio}); with them at the defaults the "
                f"tuned gains give {best['value']:.3g}")  # fmt: skip
    return (f"{head}: no one loop group explains it; the {group} gains at the defaults give "
            f"{best['value']:.3g} ({ratio})")  # fmt: skip


def _swap_flights(tuned, default, fly) -> dict:
    """The judged figure with each loop group of ``tuned`` put back to ``default``."""
    out = {}
    for group in LOOP_GROUPS:
        names = _group_names(group)
        gains = tuned.with_values(**{n: default[n] for n in names})
        ratios = {n: tuned[n] / default[n] for n in names if default[n] > 0}
        top = max(ratios, key=lambda n: abs(np.log(ratios[n]))) if ratios else names[0]
        out[group] = {
            "value": fly(gains),
            "gain": top,
            "tuned_gain": tuned[top],
            "default_gain": default[top],
        }
    return out


def off_objective(name: str, tuned, scale: float) -> list[dict]:
    """Position RMSE (whole flight and after ``steady_after``), 2 % settling, saturated
    fraction and peak tilt, per check, and the held-out verdict; a failed check is flown
    again with each loop group put back to the defaults, to name the cause.

    "default" are the gains ``rotoropt.fly`` uses without ``gains=`` (``default_gains`` at
    its 1 ms step: stronger than the 2 ms defaults the tuner starts from).
    """
    rows = []
    for label, vehicle, reference, duration, disturbances, steady, judged in checks(name, scale):
        model = rotoropt.Model(vehicle)
        row = {"check": label, "judged": judged}
        default = rotoropt.default_gains(model)

        def fly(gains, model=model, reference=reference, duration=duration, dist=disturbances):
            return rotoropt.fly(model, reference, gains=gains, duration=duration, disturbances=dist)

        for which, gains in (("default", default), ("tuned", tuned)):
            row[which] = _figures(fly(gains), steady)
        if _worse(row):
            row["swaps"] = _swap_flights(
                tuned, default, lambda g, s=steady, j=judged: _figures(fly(g), s)[j]
            )
        row["verdict"] = verdict(row)
        rows.append(row)
    return rows


def summary(input_margins: dict, disk_margin: float, loop_margins: dict) -> dict:
    """The margins at the plant input (what ``ms_max`` bounds): the largest Ms and the
    smallest gain and phase margins over the four actuator channels, each broken with
    the rest of the cascade closed, and the MIMO disk margin; then the old per-loop Ms
    (outer loops open), as extra information."""
    values = [m.to_dict() for m in input_margins.values()]
    gm = [v["gain_margin_db"] for v in values if v["gain_margin_db"] is not None]
    pm = [v["phase_margin_deg"] for v in values if v["phase_margin_deg"] is not None]
    return {
        "ms_max": max(m.ms for m in input_margins.values()),
        "gm_min_db": min(gm) if gm else None,
        "pm_min_deg": min(pm) if pm else None,
        "disk_margin": float(disk_margin),
        "loop_ms_max": max(m.ms for m in loop_margins.values()),
        "all_stable": all(m.stable for m in loop_margins.values()),
    }


def row_metrics(flown: dict) -> dict:
    north = flown["north"].metrics()
    up = flown["up"].metrics()
    return {
        "overshoot_north": north.overshoot,
        "settling_north_s": north.settling_time,
        "overshoot_up": up.overshoot,
        "settling_up_s": up.settling_time,
        "energy_J": sum(f.metrics().energy for f in flown.values()),
    }


def step_figure(name: str, before: dict, after: dict, path: Path) -> None:
    fig = Figure(figsize=(11, 3.6), layout="constrained")
    axes = fig.subplots(1, 3)
    for ax, (label, target, _) in zip(axes, STEPS, strict=True):
        for flown, style, which in ((before, "--", "default"), (after, "-", "tuned")):
            f = flown[label]
            if label == "yaw":
                ax.plot(f.time, np.degrees(f.state[:, 8]), style, label=which)
                ax.set_ylabel("yaw (deg)")
            else:
                axis = int(np.argmax(np.abs(target)))
                sign = np.sign(target[axis])
                ax.plot(f.time, sign * f.state[:, axis], style, label=which)
                ax.set_ylabel(f"{label} (m)")
        ax.set_title(f"{label} step")
        ax.set_xlabel("time (s)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="lower right")
    fig.suptitle(f"{name}: steps flown with rotoropt.fly, default vs tuned gains")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def bode_figure(name: str, problem, before, after, path: Path) -> None:
    omega = np.logspace(-1, math.log10(math.pi * before.inner_rate), 600)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # polynomial conditioning warnings (tiny inertias)
        l0 = loop_responses(problem.channels, problem.system, before.vector(), omega)
        l1 = loop_responses(problem.channels, problem.system, after.vector(), omega)
    loops = ("roll rate", "roll", "east velocity", "east", "yaw rate", "vertical velocity")
    fig = Figure(figsize=(11, 6), layout="constrained")
    mag, phase = fig.subplots(2, 1, sharex=True)
    for k, loop in enumerate(loops):
        color = f"C{k}"
        for response, style in ((l0[loop], "--"), (l1[loop], "-")):
            mag.semilogx(omega, 20 * np.log10(np.abs(response)), style, color=color)
            phase.semilogx(omega, np.degrees(np.unwrap(np.angle(response))), style, color=color)
        mag.plot([], [], "-", color=color, label=loop)
    mag.plot([], [], "k--", label="default")
    mag.plot([], [], "k-", label="tuned")
    mag.axhline(0, color="k", lw=0.5)
    phase.axhline(-180, color="k", lw=0.5)
    mag.set_ylabel("|L| (dB)")
    mag.set_ylim(-40, 60)
    phase.set_ylabel("phase of L (deg)")
    phase.set_xlabel("frequency (rad/s)")
    mag.legend(ncol=4, fontsize=8)
    for ax in (mag, phase):
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle(f"{name}: loop transfer functions at hover (inner loops closed)")
    fig.savefig(path, dpi=110)


def tune_preset(name: str, setting: dict, out: Path, gains_dir: Path, first: bool) -> dict:
    model = rotoropt.Model(rotoropt.load_vehicle(name))
    initial = rotoropt.default_gains(model, dt=DT)

    def show(step) -> None:
        if step.iteration % 5 == 0:
            progress(
                f"{name}: start {step.start} iteration {step.iteration:3d} cost "
                f"{step.cost:.5f} violation {step.violation:.1e} ({step.elapsed:.1f} s)"
            )

    options = setting["options"]
    result = rotoropt.tune_pid(model, options, initial=initial, progress=show)
    saved = result.save(gains_dir / f"{name}-tuned.toml")
    progress(f"{name}: {result.message} ({result.wall_time:.1f} s); gains -> {saved}")
    problem = tuning_problem(model, initial, options)
    baselines = []
    for method, budget in (
        ("nelder-mead", setting["nelder_mead"]),
        ("differential-evolution", setting["differential_evolution"] if first else 0),
    ):
        if budget:
            base = tune_derivative_free(problem, initial, method=method, max_evaluations=budget)
            baselines.append(base.to_dict())
            progress(
                f"{name}: {method} cost {base.initial_cost:.5f} -> {base.cost:.5f} in "
                f"{base.evaluations} simulations, {base.wall_time:.1f} s"
            )
    before = flights(model, initial, setting["fly"])
    after = flights(model, result.gains, setting["fly"])
    figures = out / "figures"
    step_figure(name, before, after, figures / f"tune_{name}_steps.png")
    bode_figure(name, problem, initial, result.gains, figures / f"tune_{name}_bode.png")
    progress(f"{name}: off-objective checks")
    checked = off_objective(name, result.gains, setting["checks"])
    _, _, terms0 = problem.simulation.values(problem.theta_of(initial))
    _, _, terms1 = problem.simulation.values(problem.theta_of(result.gains))
    return {
        "preset": name,
        "result": result.to_dict(),
        "baselines": baselines,
        "before": {
            "cost": result.initial_cost,
            "itae": float(terms0[0]),
            **row_metrics(before),
            **summary(
                result.initial_input_margins, result.initial_disk_margin, result.initial_margins
            ),
        },
        "after": {
            "cost": result.cost,
            "itae": float(terms1[0]),
            **row_metrics(after),
            **summary(result.input_margins, result.disk_margin, result.margins),
        },
        "gains_file": str(saved),
        "checks": checked,
    }


def scenario_text(options) -> str:
    """The objective's scenarios, by name, for the report."""
    scenarios = options.scenarios or default_scenarios()
    names = ", ".join(s.name for s in scenarios)
    return f"{len(scenarios)} scenarios ({names}), {options.duration:g} s each at 500 Hz"


def _f(value, digits: int = 3) -> str:
    if value is None:
        return "-"
    return f"{value:.{digits}g}"


def markdown(rows: list[dict], setting: dict, full: bool, elapsed: float) -> str:
    options = setting["options"]
    lines = [
        "# Tuning the cascaded PID (study `studies/tune_pid.py`)",
        "",
        f"Generated by `python studies/tune_pid.py{' --full' if full else ''}` in "
        f"{elapsed:.0f} s. Objective: {scenario_text(options)} (docs/tuning.md); ITAE, Ms <= "
        f"{options.ms_max:g} at the plant input; ipopt at most {options.max_iter} iterations, "
        f"converged when its NLP error is below {options.tol:g} (Solve_Succeeded) or, "
        f"acceptable, below {options.acceptable_tol:g} with the cost changing by less than "
        f"{options.acceptable_obj_change_tol:g} (relative) for {options.acceptable_iter} "
        "iterations in a row (Solved_To_Acceptable_Level). Flights for overshoot, "
        f"settling and energy: `rotoropt.fly`, {setting['fly']:g} s per step, dt = 2 ms. "
        "Margins at the plant input (what `ms_max` bounds): each actuator channel "
        "(collective, roll, pitch, yaw) broken with the rest of the cascade closed; the table "
        "gives the largest Ms and the smallest gain and phase margins over the channels, and "
        "the MIMO input disk margin. `loop Ms` is the old per-loop figure (outer loops "
        "open), for comparison only.",
        "",
        "| preset | gains | cost J | ITAE | overshoot N | settling N (s) | overshoot up |"
        " settling up (s) | energy (J) | max Ms | min GM (dB) | min PM (deg) | disk margin |"
        " loop Ms | ipopt | wall (s) |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|",
    ]
    for row in rows:
        for which in ("before", "after"):
            r = row[which]
            wall = _f(row["result"]["wall_time"], 3) if which == "after" else ""
            res = row["result"]
            status = f"{res['status']} ({res['iterations']} it.)" if which == "after" else ""
            lines.append(
                f"| {row['preset']} | {'default' if which == 'before' else 'tuned'} | "
                f"{r['cost']:.4f} | {r['itae']:.4f} | {_f(r['overshoot_north'])} | "
                f"{_f(r['settling_north_s'])} | {_f(r['overshoot_up'])} | "
                f"{_f(r['settling_up_s'])} | {r['energy_J']:.3g} | {r['ms_max']:.3f} | "
                f"{_f(r['gm_min_db'])} | {_f(r['pm_min_deg'])} | {r['disk_margin']:.3f} | "
                f"{r['loop_ms_max']:.3f} | {status} | {wall} |"
            )
    lines += [
        "",
        "## Gradient tuner against derivative-free search (same objective, same simulator)",
        "",
        "Both call the same compiled simulation of the scenarios; the derivative-free runs "
        "charge infeasible points (Ms bound violated) a penalty and keep the best "
        "feasible point. Wall time of the gradient tuner is the whole `tune_pid` call "
        "(building, loading the cached libraries, solving, margins); the baselines' is the "
        "search alone (the problem is built before).",
        "",
        "| preset | method | final cost | simulations | wall (s) |",
        "|---|---|---:|---:|---:|",
    ]
    for row in rows:
        res = row["result"]
        lines.append(
            f"| {row['preset']} | ipopt + CasADi gradients | {res['cost']:.4f} | "
            f"{res['iterations']} iterations | {res['wall_time']:.1f} |"
        )
        for base in row["baselines"]:
            lines.append(
                f"| {row['preset']} | {base['method']} | {base['cost']:.4f} | "
                f"{base['evaluations']} | {base['wall_time']:.1f} |"
            )
    lines += [
        "",
        "## Off the objective: flights users fly (default against tuned gains)",
        "",
        "`rotoropt.fly` at dt = 1 ms (the gains were tuned at 2 ms); *default*: the gains "
        "`fly` uses without `gains=` (`default_gains` at 1 ms, stronger than the 2 ms "
        "defaults of the table above); position RMSE over the "
        "whole flight and after the ramp-in, step or failure (steady), and the 2 % settling "
        "time of the step. Circles: r = 1 m, centre 1 m up, rate ramped in over one period; "
        "no drag: `vehicle.replace(aero=rotoropt.vehicle.Aero())`; mass +20 %: "
        "`Disturbances(mismatch=Mismatch(mass_scale=1.2))` (the plant is heavier, the "
        "controller keeps the nominal mass).",
        "",
        "",
        "None of these flights is in the objective. Verdict: the tuned gains may be at most "
        f"{100 * (WORSE - 1):.0f} % worse than the default ones on the judged figure (settling "
        "for the steps, the steady RMSE for the rotor failure, the RMSE otherwise); where they "
        "are, the check is flown again with each loop group of the tuned gains (horizontal "
        "position/velocity, vertical position/velocity, attitude/rate) put back to the "
        "defaults, and the verdict names the group that recovers the default figure, with "
        "its gain furthest from the default.",
        "",
        "| preset | check | RMSE default (mm) | RMSE tuned (mm) | steady default (mm) |"
        " steady tuned (mm) | settling default (s) | settling tuned (s) | verdict |",
        "|---|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for row in rows:
        for check in row["checks"]:
            d, t = check["default"], check["tuned"]
            lines.append(
                f"| {row['preset']} | {check['check']} | {d['rmse_mm']:.2f} | "
                f"{t['rmse_mm']:.2f} | {d['steady_rmse_mm']:.2f} | {t['steady_rmse_mm']:.2f} | "
                f"{_f(d['settling_s'])} | {_f(t['settling_s'])} | {check['verdict']} |"
            )
    lines += ["", "Figures: `figures/tune_<preset>_steps.png`, `figures/tune_<preset>_bode.png`."]
    for row in rows:
        lines.append(f"- {row['preset']}: {row['result']['message']}")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--full", action="store_true", help="four presets, default settings")
    parser.add_argument(
        "--out", default=None, help=f"output folder (default: docs with --full, else ./{SHORT_OUT})"
    )
    parser.add_argument("--gains", default=None, help="folder of the tuned gains files")
    parser.add_argument(
        "--markdown-only",
        action="store_true",
        help="rewrite tune_pid.md from the tune_pid.json in --out (no tuning, no flights)",
    )
    parser.add_argument(
        "--checks-only",
        action="store_true",
        help="fly the held-out checks again with the gains files, update tune_pid.json/.md",
    )
    args = parser.parse_args(argv)
    setting = FULL if args.full else SHORT
    out = study_folder(args.out, args.full, SHORT_OUT)
    gains_dir = (
        Path(args.gains)
        if args.gains
        else (ROOT / "studies" / "gains" if args.full else out / "gains")
    )
    gains_dir.mkdir(parents=True, exist_ok=True)
    if args.markdown_only or args.checks_only:
        saved = json.loads((out / "tune_pid.json").read_text())
        for row in saved["rows"] if args.checks_only else ():
            progress(f"{row['preset']}: off-objective checks")
            tuned = rotoropt.pid.load_gains(
                gains_dir / f"{row['preset']}-tuned.toml",
                base=rotoropt.default_gains(rotoropt.load_vehicle(row["preset"])),
            )
            row["checks"] = off_objective(row["preset"], tuned, setting["checks"])
        if args.checks_only:
            atomic_write_text(out / "tune_pid.json", json.dumps(saved, indent=1) + "\n")
        text = markdown(saved["rows"], setting, args.full, saved["elapsed_s"])
        atomic_write_text(out / "tune_pid.md", text)
        return 0
    began = time.perf_counter()
    rows = []
    for k, name in enumerate(setting["presets"]):
        progress(f"tuning {name} ({k + 1}/{len(setting['presets'])})")
        rows.append(tune_preset(name, setting, out, gains_dir, first=k == 0))
    elapsed = time.perf_counter() - began
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(
        out / "tune_pid.json",
        json.dumps(
            {
                "setting": {**setting, "options": setting["options"].to_dict()},
                "rows": rows,
                "elapsed_s": elapsed,
            },
            indent=1,
        )
        + "\n",
    )
    atomic_write_text(out / "tune_pid.md", markdown(rows, setting, args.full, elapsed))
    progress(f"wrote {out / 'tune_pid.md'} and {out / 'tune_pid.json'} ({elapsed:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
