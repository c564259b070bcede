"""Study: tune the cascaded PID of several presets by gradient-based optimisation.

    python studies/tune_pid.py [--full] [--out DIR] [--gains DIR] [--checks-only]
                               [--markdown-only]

The short setting (default) writes to ``./tune-pid-short``; only ``--full`` (or an
explicit ``--out docs``) writes the published ``docs/tune_pid.md``.

For every preset: :func:`rotoropt.tune_pid` with :class:`rotoropt.tuning.TuningOptions`'
defaults (ipopt, CasADi gradients through the unrolled nonlinear closed loop, Ms <= 1.7 at
the plant input), then a derivative-free
baseline (scipy Nelder-Mead, and differential evolution on the first preset) on the same
compiled objective and constraints. Writes ``tune_pid.md`` and ``tune_pid.json`` to
``--out``, figures ``figures/tune_<preset>_steps.png`` (steps flown with
:func:`rotoropt.fly`, default against tuned gains) and ``figures/tune_<preset>_bode.png``
(python-control loop frequency responses before and after), and the tuned gains to
``<gains>/<preset>-tuned.toml`` (read by ``rotoropt fly --gains``; default folder
``studies/gains`` with ``--full``, ``<out>/gains`` otherwise).

After tuning, every preset flies the held-out checks of ``tune_pid_checks.py`` with
:func:`rotoropt.fly` (1 ms steps, default against tuned gains, none in the objective): a
1 m circle at 0.2 Hz without drag, a 2 m step, the circle on a plant 20 % heavier, a faster
circle (2.6 s), the PID-vs-MPC figure-eight at the tilt limit, the step with the inertia
20 % larger, and for the hexacopter a rotor failure in hover, each with its verdict (tuned
at most 10 % worse) and, where that fails, its measured cause. ``--checks-only`` flies them
again from the gains files; ``--markdown-only`` rewrites the page from the JSON.

The short setting (default, for CI) tunes the Crazyflie on 1 s scenarios with a few
iterations and flies shortened checks; ``--full`` tunes four presets with the defaults
(six 3 s scenarios at 500 Hz).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import rotoropt
from rotoropt.files import atomic_write_text, study_folder
from rotoropt.tuning import default_scenarios, tune_derivative_free, tuning_problem

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the held-out checks next to it
from tune_pid_checks import WORSE, off_objective  # noqa: E402
from tune_pid_figures import STEPS, bode_figure, step_figure  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SHORT_OUT = "tune-pid-short"
DT = 2e-3  # 500 Hz physics, as in the tuning objective
# The tuner's settings: TuningOptions' defaults (what `rotoropt tune` uses) in the full
# setting; 1 s scenarios and 6 iterations, uncompiled, in the short one.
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
    # On the SX virtual machine: a cold cache would compile the period library (~25 s of
    # CPU) for a run that needs a few simulations; CI runs this setting.
    "options": rotoropt.tuning.TuningOptions(dt=DT, duration=1.0, max_iter=6, compiled=False),
    "nelder_mead": 40,
    "differential_evolution": 0,
    "fly": 2.0,
    "checks": 0.25,
}


def progress(message: str) -> None:
    print(f"[tune_pid] {message}", file=sys.stderr, flush=True)


def flights(model, gains, duration: float) -> dict:
    """The step flights (``rotoropt.fly``) with these gains: results and metrics."""
    out = {}
    for name, target, yaw in STEPS:
        reference = rotoropt.references.step(target, yaw=yaw, start_yaw=0.0)
        out[name] = rotoropt.fly(model, reference, gains=gains, duration=duration, dt=DT)
    return out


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
