"""Figures (a face: only this module and the studies draw). Uses the Agg backend,
without touching global matplotlib state."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from rotoropt._util.output import atomic_write, figure_format
from rotoropt.model._simulate import SimulationResult


def plot_open_loop(result: SimulationResult, *, title: str, path: str | Path) -> Path:
    """Position, attitude, rates and rotor inputs of an open-loop run, saved to ``path``."""
    fig = Figure(figsize=(10, 7), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True)
    t = result.time
    panels = (
        (axes[0, 0], ("x", "y", "z"), 1.0, "position (m)"),
        (axes[0, 1], ("phi", "theta", "psi"), 180 / np.pi, "attitude (deg)"),
        (axes[1, 0], ("p", "q", "r"), 1.0, "body rates (rad/s)"),
    )
    for ax, names, scale, label in panels:
        for name in names:
            ax.plot(t, result[name] * scale, label=name)
        ax.set_ylabel(label)
        ax.legend(loc="best")
        ax.grid(True, alpha=0.3)
    ax = axes[1, 1]
    for name in result.input_names:
        ax.plot(t, result[name], label=name)
    ax.set_ylabel(
        "rotor speed (rad/s)" if result.input_names[0].startswith("Omega") else "voltage (V)"
    )
    ax.legend(loc="best", ncol=2)
    ax.grid(True, alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("time (s)")
    fig.suptitle(title)
    kind = figure_format(path)
    return atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=120, format=kind))
