"""Figure of an identification's residuals per signal (matplotlib, imported on use)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["plot_residuals"]

_GROUPS = (
    ("position (m)", ("x", "y", "z")),
    ("body velocity (m/s)", ("u", "v", "w")),
    ("attitude (rad)", ("phi", "theta", "psi")),
    ("rates (rad/s)", ("p", "q", "r")),
)


def plot_residuals(result, path: str | Path | None = None):
    """Logged minus predicted, one panel per state group (and rotor speeds if fitted)."""
    from matplotlib.figure import Figure

    from rotoropt._util.output import atomic_write, figure_format

    kind = figure_format(path) if path is not None else None
    names = list(result.signal_names)
    groups = list(_GROUPS)
    speeds = tuple(n for n in names if n.startswith("Omega_"))
    if speeds and np.any(np.isfinite(result.residual[:, names.index(speeds[0])])):
        groups.append(("rotor speed (rad/s)", speeds))
    figure = Figure(figsize=(9, 2.0 * len(groups)), layout="constrained")
    axes = figure.subplots(len(groups), 1, sharex=True, squeeze=False)[:, 0]
    for ax, (label, members) in zip(axes, groups, strict=True):
        for name in members:
            column = result.residual[:, names.index(name)]
            if np.any(np.isfinite(column)):
                rms = np.sqrt(np.nanmean(column**2))
                ax.plot(result.time, column, lw=0.6, label=f"{name} (RMS {rms:.2g})")
        ax.set_ylabel(label)
        ax.legend(loc="upper right", fontsize=7, ncol=len(members))
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    figure.suptitle(f"Residuals (logged - predicted): {result.log_source}", fontsize=9)
    if path is not None:
        atomic_write(Path(path), lambda tmp: figure.savefig(tmp, dpi=110, format=kind))
    return figure
