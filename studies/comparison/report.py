"""Figures (matplotlib ``Figure`` objects, saved as PNG) and the Markdown page."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

import rotoropt

from .controllers import CONTROLLERS
from .runs import MPC_TIMING, PID_TIMING, Run
from .scenarios import Scenario

__all__ = ["scenario_figure", "summary_figure", "markdown", "ACCEPTANCE_RMSE"]

ACCEPTANCE_RMSE = 0.01
"""m: the issue's bound on the Crazyflie circle (rotorpy's geometric controller: ~5 cm)."""
_LABELS = {spec.key: spec.label for spec in CONTROLLERS}
_FLOOR_MM = 1e-3
_CURVES = ("circle", "fast_circle", "figure_eight", "mass_error")


def scenario_figure(scenario: Scenario, runs: list[Run], path: Path) -> Figure:
    """Path (top view, or position against time), error and rotor commands per controller."""
    fig = Figure(figsize=(3.4 * len(runs), 8.4), layout="constrained")
    axes = fig.subplots(3, len(runs), squeeze=False)
    for column, run in enumerate(runs):
        top, middle, bottom = axes[:, column]
        top.set_title(_LABELS[run.controller], fontsize=10)
        if run.result is None:
            for ax in (top, middle, bottom):
                ax.text(
                    0.5,
                    0.5,
                    f"{run.status}\n{run.message}",
                    ha="center",
                    va="center",
                    transform=ax.transAxes,
                    fontsize=8,
                    wrap=True,
                )
                ax.set_xticks([])
                ax.set_yticks([])
            continue
        r = run.result
        t = r.time
        if scenario.name in _CURVES:
            top.plot(r.reference[:, 1], r.reference[:, 0], "k--", lw=1, label="reference")
            top.plot(r.state[:, 1], r.state[:, 0], lw=1.2, label="flight")
            top.set_xlabel("east (m)")
            top.set_ylabel("north (m)")
            top.set_aspect("equal", adjustable="datalim")
        else:
            for k, name in enumerate(("north", "east", "up")):
                sign = -1.0 if k == 2 else 1.0
                (line,) = top.plot(t, sign * r.state[:, k], lw=1.2, label=name)
                top.plot(t, sign * r.reference[:, k], "--", lw=0.8, color=line.get_color())
            top.set_xlabel("time (s)")
            top.set_ylabel("position (m)")
        top.legend(loc="best", fontsize=7)
        # Floor at 1 um: below that the log axis only shows rounding in the first steps.
        middle.plot(t, np.maximum(1e3 * r.position_error, _FLOOR_MM), lw=1)
        middle.set_yscale("log")
        middle.set_ylim(bottom=_FLOOR_MM)
        middle.set_xlabel("time (s)")
        middle.set_ylabel("position error (mm)")
        middle.grid(True, alpha=0.3, which="both")
        ratio = r.rotor_command / r.omega_max
        for i in range(r.n_rotors):
            bottom.plot(t, ratio[:, i], lw=0.7)
        bottom.axhline(1.0, color="r", ls=":", lw=1)
        bottom.set_ylim(-0.05, 1.08)
        bottom.set_xlabel("time (s)")
        bottom.set_ylabel("rotor command / Omega_max")
    fig.suptitle(scenario.title, fontsize=11)
    fig.savefig(path, dpi=80)
    return fig


def summary_figure(scenarios: list[Scenario], runs: dict, path: Path) -> Figure:
    """Position RMSE of every scenario and controller (log scale); a run that did not
    finish (diverged, skipped) is marked with its status where its bar would be."""
    fig = Figure(figsize=(9, 4.2), layout="constrained")
    ax = fig.subplots()
    width = 0.8 / len(CONTROLLERS)
    x = np.arange(len(scenarios))
    missing = []
    for k, spec in enumerate(CONTROLLERS):
        values = [
            runs[(s.name, spec.key)].metrics.get("rmse", np.nan) * 1e3
            if runs[(s.name, spec.key)].status == "ok"
            else np.nan
            for s in scenarios
        ]
        where = x + (k - (len(CONTROLLERS) - 1) / 2) * width
        bars = ax.bar(where, values, width, label=spec.label)
        for j, s in enumerate(scenarios):
            if runs[(s.name, spec.key)].status != "ok":
                missing.append((where[j], runs[(s.name, spec.key)].status, bars.patches[j]))
    ax.set_yscale("log")
    bottom = ax.get_ylim()[0]
    for position, status, patch in missing:
        ax.plot(
            position, bottom, marker="x", ms=8, mew=2, color=patch.get_facecolor(), clip_on=False
        )
        ax.text(position, bottom * 1.15, status, rotation=90, ha="center", va="bottom", fontsize=7)
    ax.axhline(ACCEPTANCE_RMSE * 1e3, color="k", ls=":", lw=1, label="1 cm")
    ax.set_xticks(x, [s.name for s in scenarios], rotation=20)
    ax.set_yscale("log")
    ax.set_ylabel("position RMSE (mm)")
    ax.legend(loc="best", fontsize=8)
    ax.grid(True, axis="y", alpha=0.3, which="both")
    fig.savefig(path, dpi=90)
    return fig


# ------------------------------------------------------------------ markdown
def _mm(value) -> str:
    return "-" if value is None else f"{1e3 * value:.2f}"


def _s(value) -> str:
    return "-" if value is None else f"{value:.2f}"


def _us(value) -> str:
    return f"{1e6 * value:.0f}"


def _row(run: Run) -> str:
    label = _LABELS[run.controller]
    if run.status != "ok":
        return f"| {label} | {run.status}: {run.message} |" + " |" * 10
    m = run.metrics
    return (
        f"| {label} | {_mm(m['rmse'])} | {_mm(m['steady_rmse'])} | {_mm(m['max_error'])} | "
        f"{_s(m['settling_time'])} | {m['energy']:.2f} | {100 * m['saturated_fraction']:.1f} | "
        f"{100 * m['rotor_limit_fraction']:.1f} | {m['max_tilt_deg']:.1f} | "
        f"{_us(m['step_time_median'])} | {_us(m['step_time_p99'])} | {m['failures']} "
        f"({m['iteration_limited']}) |"
    )


_HEADER = (
    "| controller | RMSE (mm) | steady RMSE (mm) | max error (mm) | settling (s) | "
    "energy (J) | saturated (%) | rotor at limit (%) | max tilt (deg) | "
    "step time median (us) | p99 (us) | failures (capped) |\n"
    "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"
)


def _findings(scenarios: list[Scenario], runs: dict) -> list[str]:
    lines = []
    circle = [s for s in scenarios if s.name == "circle"]
    if circle:
        lines.append(
            "**Acceptance (Crazyflie circle, r = 1 m, 0.2 Hz, the preset as shipped with its "
            "rotor drag; bound 1 cm RMSE; rotorpy's geometric controller: 16 mm on the same "
            "circle with drag on, issue #13):**"
        )
        lines.append("")
        for spec in CONTROLLERS:
            run = runs[("circle", spec.key)]
            if run.status != "ok":
                lines.append(f"- {spec.label}: {run.status} ({run.message}).")
                continue
            rmse = run.metrics["rmse"]
            verdict = (
                f"meets the bound ({ACCEPTANCE_RMSE / rmse:.0f}x below it)"
                if rmse < ACCEPTANCE_RMSE
                else f"does NOT meet the bound: {rmse / ACCEPTANCE_RMSE:.2f}x it "
                f"({1e3 * (rmse - ACCEPTANCE_RMSE):.1f} mm over)"
            )
            lines.append(
                f"- {spec.label}: RMSE {_mm(rmse)} mm over the whole flight, "
                f"{_mm(run.metrics['steady_rmse'])} mm after the 5 s ramp; {verdict}."
            )
        lines.append("")
    lines.append("**Best position RMSE per scenario:**")
    lines.append("")
    for s in scenarios:
        ok = [runs[(s.name, c.key)] for c in CONTROLLERS if runs[(s.name, c.key)].status == "ok"]
        if not ok:
            lines.append(f"- {s.name}: no controller completed the flight.")
            continue
        ranked = sorted(ok, key=lambda r: r.metrics["rmse"])
        text = ", ".join(f"{_LABELS[r.controller]} {_mm(r.metrics['rmse'])} mm" for r in ranked)
        failed = [
            f"{_LABELS[c.key]} {runs[(s.name, c.key)].status}"
            for c in CONTROLLERS
            if runs[(s.name, c.key)].status != "ok"
        ]
        failed += [f"{_LABELS[r.controller]} {r.message}" for r in ok if r.message]
        lines.append(f"- {s.name}: {text}" + (f"; {', '.join(failed)}" if failed else "") + ".")
    lines.append("")
    step = [runs.get(("step", c.key)) for c in CONTROLLERS if c.kind == "python"]
    if any(run is not None and run.status == "diverged" for run in step):
        lines += [
            "On the Crazyflie step the MPCs diverge at once: the QP asks for a large "
            "pitch moment, and the Crazyflie's motors (72 ms lag, no active braking) do "
            "not follow the command (the MPCs model the closed speed loop only as a linear "
            "first-order lag, which stops holding once the voltage saturates: "
            "rotoropt/_mpc_actuator.py, docs/mpc.md). With ideal actuators "
            "(`rotoropt.fly(..., motors=False)`) the linear MPC flies the same step.",
            "",
        ]
    return lines


def markdown(
    scenarios: list[Scenario], runs: dict, *, full: bool, gains: dict, wall_time: float
) -> str:
    """The comparison page: settings, findings, one table and one figure per scenario."""
    command = "python studies/pid_vs_mpc.py" + (" --full" if full else "")
    lines = [
        "# PID versus MPC: the comparison study",
        "",
        f"Generated by `{command}` ({'full' if full else 'short'} setting, "
        f"{wall_time:.0f} s wall time on a shared 2-core machine). Every controller flies the "
        "same plant (`rotoropt.fly`: rigid body, BLDC motors with their speed loop, Heun "
        "at 1 kHz), the same references and disturbances, and is scored by the same metrics.",
        "",
        "Controllers:",
        "",
        "- **PID (default gains)**: the cascaded PID with `rotoropt.default_gains` "
        "(position/velocity at 100 Hz, attitude/rate/allocation at 500 Hz), compiled with "
        "the plant.",
        "- **PID (tuned gains)**: the same PID with tuned gains; per vehicle:",
    ]
    for preset, source in gains.items():
        if source is None:
            lines.append(f"  - {preset}: no tuned gains (the tuned PID is not run).")
        else:
            lines.append(f"  - {preset}: {source.origin}: {source.detail}")
    lines += [
        "- **linear MPC**: `rotoropt.LinearMpc` defaults (condensed QP about hover, N = 20 "
        "at 50 Hz, the unconstrained answer when it meets every row and OSQP otherwise, "
        "offset-free disturbance estimate, soft 35 deg tilt limit).",
        "- **nonlinear MPC (RTI)**: `rotoropt.NonlinearMpc` defaults (multiple shooting on "
        "the full model with the closed-form inflow, one Gauss-Newton SQP step per control "
        "step, its exact Riccati answer when no row is active and OSQP otherwise, N = 20 at "
        "50 Hz).",
        "",
        "Columns: RMSE and max error of the 3-D position over the whole flight; steady "
        "RMSE from the time given per scenario; settling time into the 2 % band (steps "
        "only); electrical energy; *saturated*: the flight's own flag (for the PID, the "
        "allocation could not deliver the wanted wrench; for the MPCs, a command had to be "
        "clipped, which their box constraints make rare); *rotor at limit*: the same "
        "measure for all, the share of time any working rotor is commanded to within 0.1 % "
        "of `Omega_max` of its lower or upper bound; step time: wall time per control "
        "step; failures: MPC steps where the solver failed and the shifted previous plan "
        "was applied (in brackets, steps stopped at the iteration or time cap).",
        "",
        f"Step times are not measured the same way, because the PID runs inside the "
        f"compiled plant loop: for the PID, the {PID_TIMING}; for the MPCs, the "
        f"{MPC_TIMING}. The PID also runs at twice the outer rate of the MPCs.",
        "",
        "## Findings",
        "",
        *_findings(scenarios, runs),
        "![RMSE summary](figures/comparison_summary.png)",
        "",
    ]
    for s in scenarios:
        lines += [
            f"## {s.name}: {s.title}",
            "",
            f"{s.note[0].upper()}{s.note[1:]}. Duration {s.duration:g} s; steady RMSE from "
            f"t = {s.steady_after:g} s.",
            "",
            f"Feasibility: {_demand_line(s)}.",
            "",
        ]
        lines += [_HEADER]
        lines += [_row(runs[(s.name, c.key)]) for c in CONTROLLERS]
        lines += ["", f"![{s.name}](figures/comparison_{s.name}.png)", ""]
    lines += _notes()
    return "\n".join(lines) + "\n"


def _demand_line(scenario: Scenario) -> str:
    """The reference's tilt and thrust demand on the vehicle (references.reference_demand)."""
    model = rotoropt.Model(scenario.vehicle)
    demand = rotoropt.references.reference_demand(model, scenario.reference, scenario.duration)
    line = demand.summary()
    if not demand.feasible:
        scale = rotoropt.references.feasible_time_scale(
            model, scenario.reference, scenario.duration
        )
        line += f"; flown {scale:.2f} times slower it would be within them"
    return line


def _notes() -> list[str]:
    return [
        "## Reading the numbers",
        "",
        "- Both MPCs plan over 0.4 s of the previewed reference; the PID sees only the "
        "current reference row (position, velocity and acceleration feed-forward). On smooth "
        "references this preview, and the model-based feed-forward of attitude and inputs, "
        "is what separates sub-millimetre MPC tracking from the PID's lag.",
        "- The PID feeds forward the reference velocity, acceleration and, through the "
        "attitude-rate feed-forward, its jerk (estimated from successive acceleration "
        "feed-forwards, one outer period behind; docs/closed-loop.md). What it lacks is the "
        "preview: on a curve its remaining error is that one-period delay, on a fast curve "
        "or at the tilt limit it cannot plan ahead as the MPCs do.",
        "- Tuned gains come from studies/tune_pid.py, whose objective includes a circle, a "
        "circle on a 20 % heavier plant and a steady wind besides the steps, yaw step and "
        "gust (docs/tuning.md).",
        "- The MPCs' offset-free estimate removes constant errors (drag, the mass error) "
        "within a few tenths of a second; the PID's integrators are deliberately slow "
        "(docs/closed-loop.md) unless tuned.",
        "- Every controller gets the rotor-health signal. The PID's allocation removes the "
        "failed rotor; the MPCs pin its input at zero speed and solve their references over "
        "the healthy rotors (docs/mpc.md), which on the PNPNPN hexacopter also stops the "
        "opposite rotor. A single failure there costs yaw authority in one direction "
        "(trim_and_modes.md), so every controller lets the heading drift.",
        "- Step times are wall-clock times on a shared 2-core machine; the 99th "
        "percentiles in particular include scheduler noise. See docs/benchmarks.md and "
        "docs/mpc.md for dedicated measurements.",
        "",
    ]
