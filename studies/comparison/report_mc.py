"""The Monte-Carlo part of the report: distribution figures, tables and the JSON block."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from rotoropt.vehicle import Aero

from .controllers import CONTROLLERS
from .monte_carlo import (
    DISPERSION,
    MC_METRICS,
    SENSOR_NOISE,
    WEATHER,
    seeds_record,
    turbulence_description,
)

__all__ = ["mc_figure", "mc_markdown", "mc_json"]

_LABELS = {spec.key: spec.label for spec in CONTROLLERS}
# Metric -> (column title, factor to the shown unit).
_SHOWN = {
    "rmse": ("RMSE (mm)", 1e3),
    "steady_rmse": ("steady RMSE (mm)", 1e3),
    "max_error": ("max error (mm)", 1e3),
    "final_error": ("final error (mm)", 1e3),
    "settling_time": ("settling (s)", 1.0),
    "overshoot": ("overshoot (%)", 100.0),
    "energy": ("energy (J)", 1.0),
    "saturated_fraction": ("saturated (%)", 100.0),
    "max_tilt": ("max tilt (deg)", 180.0 / np.pi),
}
_FIGURE_METRICS = ("rmse", "max_error", "energy", "max_tilt")
_COLOURS = {"light": "tab:blue", "moderate": "tab:orange"}


def _cases_of(keys, scenario: str) -> dict:
    return {(k[1], k[2]): c for c, k in enumerate(keys) if k[0] == scenario}


def mc_figure(scenario, dataset, keys, path: Path) -> Figure:
    """Box plots of the flights that did not fail, per controller and turbulence level,
    for RMSE, max error, energy and max tilt; failures are counted above each box."""
    cases = _cases_of(keys, scenario.name)
    controllers = [s.key for s in CONTROLLERS if any((s.key, w) in cases for w in WEATHER)]
    fig = Figure(figsize=(3.2 * len(_FIGURE_METRICS), 3.6), layout="constrained")
    axes = fig.subplots(1, len(_FIGURE_METRICS), squeeze=False)[0]
    status = dataset["status"].values
    for ax, metric in zip(axes, _FIGURE_METRICS, strict=True):
        title, factor = _SHOWN[metric]
        values = dataset[metric].values
        for j, key in enumerate(controllers):
            for i, level in enumerate(WEATHER):
                c = cases.get((key, level))
                if c is None:
                    continue
                ok = status[c] == 0
                data = factor * values[c][ok & np.isfinite(values[c])]
                where = j + (i - 0.5) * 0.38
                if data.size:
                    box = ax.boxplot(
                        data, positions=[where], widths=0.32, whis=(5, 95), patch_artist=True
                    )
                    box["boxes"][0].set_facecolor(_COLOURS[level])
                    box["boxes"][0].set_alpha(0.6)
                failed = int(np.sum(~ok))
                if failed:
                    ax.annotate(
                        f"{failed} failed",
                        (where, 1.0),
                        xycoords=("data", "axes fraction"),
                        ha="center",
                        va="top",
                        fontsize=6,
                        color="r",
                        rotation=90,
                    )
        # The whole label, on two lines: "PID" alone would name two controllers.
        ax.set_xticks(
            range(len(controllers)), [_LABELS[k].replace(" (", "\n(") for k in controllers]
        )
        ax.tick_params(axis="x", labelsize=7, rotation=20)
        ax.set_title(title, fontsize=9)
        if metric in ("rmse", "max_error"):
            ax.set_yscale("log")
        ax.grid(True, axis="y", alpha=0.3, which="both")
    for level in WEATHER:
        axes[-1].plot([], [], "s", color=_COLOURS[level], alpha=0.6, label=f"{level} turbulence")
    axes[-1].legend(fontsize=7, loc="best")
    n = dataset.sizes["sample"]
    fig.suptitle(
        f"{scenario.name}: {n} samples per box (box: quartiles, whiskers: 5-95 %)", fontsize=10
    )
    fig.savefig(path, dpi=80)
    return fig


def _band(entry, metric: str) -> str:
    stats = entry.get(metric)
    if stats is None:
        return "-"
    f = _SHOWN[metric][1]
    return f"{f * stats['median']:.3g} [{f * stats['p5']:.3g}, {f * stats['p95']:.3g}]"


def mc_table(scenario, keys, summary) -> list[str]:
    """One row per controller and turbulence level: failure rate, median [5 %, 95 %]."""
    cases = _cases_of(keys, scenario.name)
    header = "| controller | turbulence | failed | " + " | ".join(_SHOWN[m][0] for m in MC_METRICS)
    lines = [header + " |", "|---|---|---:|" + "---:|" * len(MC_METRICS)]
    for spec in CONTROLLERS:
        for level in WEATHER:
            c = cases.get((spec.key, level))
            if c is None:
                continue
            e = summary[c]
            failed = f"{e['failures']}/{e['samples']} ({100 * e['failure_rate']:.0f} %)"
            cells = " | ".join(_band(e, m) for m in MC_METRICS)
            lines.append(f"| {spec.label} | {level} | {failed} | {cells} |")
    return lines


def mc_markdown(chosen, dataset, keys, summary, *, wall_time: float, backend: str) -> list[str]:
    """The section "Monte-Carlo" of the page: settings, then one table and figure each."""
    turb = turbulence_description()
    n = dataset.sizes["sample"]
    noise = SENSOR_NOISE
    lines = [
        "## Monte-Carlo",
        "",
        f"Every scenario and controller flown {n} time{'s' * (n != 1)} at each turbulence level "
        f"(`rotoropt.sim.sweep`, {backend}, {wall_time:.0f} s wall time). Each sample is a "
        f"plant dispersed uniformly by mass +-{100 * DISPERSION['mass']:.0f} %, inertia "
        f"+-{100 * DISPERSION['inertia']:.0f} % and thrust coefficient "
        f"+-{100 * DISPERSION['k_thrust']:.0f} % (the controllers keep the nominal model), "
        "in Dryden turbulence (MIL-F-8785C low altitude at h = 10 ft: "
        + "; ".join(
            f"{level} (W20 = {t['w20_knots']:g} kt): sigma (u, v, w) = "
            f"{', '.join(f'{s:g}' for s in t['sigma'])} m/s, L = "
            f"{', '.join(f'{x:g}' for x in t['length_scale'])} m"
            for level, t in turb.items()
        )
        + f", carried past at {turb['light']['airspeed']:g} m/s), with sensor noise of the "
        f"Crazyflie's class (position {1e3 * noise.position:g} mm, velocity "
        f"{1e2 * noise.velocity:g} cm/s, attitude {1e3 * noise.attitude:g} mrad, rates "
        f"{1e3 * noise.rates:g} mrad/s), on top of the scenario's own disturbances. Sample "
        "`s` is the same plant and the same turbulence and noise seed for every controller "
        f"(seed {dataset.attrs['seed']}; every sample's draws and seeds are in "
        "comparison.json).",
        "",
        "Metrics are sampled every 10 ms for every controller (so they differ slightly "
        "from the 1 kHz figures of the nominal tables). Cells: median [5 %, 95 %] over the "
        "flights that did not fail; *failed*: diverged, or ended more than 1 m from the "
        "reference.",
        "",
    ]
    for scenario in chosen:
        if not any(k[0] == scenario.name for k in keys):
            continue
        lines += [f"### {scenario.name}", ""]
        if scenario.vehicle.aero == Aero():
            lines += [
                "This vehicle is flown without aerodynamic effects (the acceptance case), so "
                "the turbulence does not act on it: the spread comes from the dispersion and "
                "the sensor noise.",
                "",
            ]
        lines += mc_table(scenario, keys, summary)
        lines += ["", f"![{scenario.name} Monte-Carlo](figures/comparison_mc_{scenario.name}.png)"]
        lines.append("")
    return lines


def mc_json(dataset, keys, summary, *, wall_time: float, backend: str) -> dict:
    """The ``monte_carlo`` block of comparison.json."""
    return {
        "samples": int(dataset.sizes["sample"]),
        "backend": backend,
        "wall_time": wall_time,
        "dispersion": DISPERSION,
        "turbulence": turbulence_description(),
        "sensor_noise": {
            "position": SENSOR_NOISE.position,
            "velocity": SENSOR_NOISE.velocity,
            "attitude": SENSOR_NOISE.attitude,
            "rates": SENSOR_NOISE.rates,
        },
        "seeds": seeds_record(dataset),
        "cases": [
            {"scenario": k[0], "controller": k[1], "turbulence": k[2], **summary[c]}
            for c, k in enumerate(keys)
        ],
    }
