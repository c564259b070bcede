"""Figures of closed-loop flights (a face: draws, never computes physics)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from rotoropt._util.output import atomic_write, figure_format

__all__ = ["plot_flight"]


def plot_flight(result, *, path: str | Path | None = None) -> Figure:
    """3-D path against the reference; position, attitude and rates against their references;
    rotor speeds and voltages with their limits. Saved to ``path`` when given."""
    fig = Figure(figsize=(13, 9), layout="constrained")
    grid = fig.add_gridspec(3, 3)
    _path_panel(fig.add_subplot(grid[0:2, 0], projection="3d"), result)
    _position_panel(fig.add_subplot(grid[0, 1]), result)
    ax = fig.add_subplot(grid[0, 2])
    ax.plot(result.time, result.position_error * 1000)
    ax.set_ylabel("position error (mm)")
    _attitude_panel(fig.add_subplot(grid[1, 1]), result)
    _rates_panel(fig.add_subplot(grid[1, 2]), result)
    _rotor_speed_panel(fig.add_subplot(grid[2, 0:2]), result)
    _voltage_panel(fig.add_subplot(grid[2, 2]), result)
    for a in fig.axes[1:]:
        a.grid(True, alpha=0.3)
        if a.get_subplotspec().rowspan.stop == 3:
            a.set_xlabel("time (s)")
    fig.suptitle(f"{result.vehicle}: {result.controller} flight")
    if path is not None:
        kind = figure_format(path)
        atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, format=kind))
    return fig


def _path_panel(ax3, result) -> None:
    # NED drawn as north, east, up so that "up" is up on the page.
    ax3.plot(
        result.reference[:, 0],
        result.reference[:, 1],
        -result.reference[:, 2],
        "k--",
        lw=1,
        label="reference",
    )
    ax3.plot(
        result.state[:, 0],
        result.state[:, 1],
        -result.state[:, 2],
        lw=1.5,
        marker="o",
        markevery=[0],  # the start: a hover's path is a single point
        label="flight",
    )
    ax3.set_xlabel("north (m)")
    ax3.set_ylabel("east (m)")
    ax3.set_zlabel("up (m)")
    _cube_limits(ax3, np.vstack([result.reference[:, 0:3], result.state[:, 0:3]]))
    ax3.legend(loc="upper left")


def _position_panel(ax, result) -> None:
    t = result.time
    for k, name in enumerate(("north", "east", "up")):
        sign = -1 if k == 2 else 1
        (line,) = ax.plot(t, sign * result.state[:, k], label=name)
        ax.plot(t, sign * result.reference[:, k], "--", color=line.get_color(), lw=1)
    ax.set_ylabel("position (m)")
    ax.legend(loc="best", fontsize=8)


def _attitude_panel(ax, result) -> None:
    """Euler angles against the PID's attitude reference (the yaw reference otherwise)."""
    t = result.time
    attitude_ref = result.internals.get("attitude_ref")
    for k, name in enumerate(("phi", "theta", "psi")):
        (line,) = ax.plot(t, np.degrees(result.state[:, 6 + k]), label=name)
        ref = (
            attitude_ref[:, k]
            if attitude_ref is not None
            else (result.reference[:, 9] if k == 2 else None)
        )
        if ref is not None:
            ax.plot(t, np.degrees(ref), "--", color=line.get_color(), lw=1)
    ax.set_ylabel("attitude (deg)")
    ax.legend(loc="best", fontsize=8)


def _rates_panel(ax, result) -> None:
    t = result.time
    rate_ref = result.internals.get("rate_ref")
    for k, name in enumerate(("p", "q", "r")):
        (line,) = ax.plot(t, result.state[:, 9 + k], label=name)
        if rate_ref is not None:
            ax.plot(t, rate_ref[:, k], "--", color=line.get_color(), lw=1)
    ax.set_ylabel("body rates (rad/s)")
    ax.legend(loc="best", fontsize=8)


def _rotor_speed_panel(ax, result) -> None:
    for i in range(result.n_rotors):
        ax.plot(result.time, result.rotor_speed[:, i], lw=1, label=f"Omega_{i + 1}")
    if result.omega_max.size:
        ax.axhline(float(np.min(result.omega_max)), color="r", ls=":", label="Omega_max")
        ax.axhline(float(np.max(result.omega_min)), color="b", ls=":", label="Omega_min")
    ax.set_ylabel("rotor speed (rad/s)")
    ax.legend(loc="best", fontsize=7, ncol=4)


def _voltage_panel(ax, result) -> None:
    for i in range(result.n_rotors):
        ax.plot(result.time, result.voltage[:, i], lw=1)
    if result.v_max.size:
        ax.axhline(float(np.min(result.v_max)), color="r", ls=":", label="v_max")
        ax.legend(loc="best", fontsize=8)
    ax.set_ylabel("voltage (V)")


#: Smallest half-width of the 3-D panel (m): a hover or a short step moves the vehicle by
#: millimetres, and autoscaling to that range shows rounding noise (1e-19 m offsets).
_MIN_HALF_WIDTH = 0.25


def _cube_limits(ax, points: np.ndarray) -> None:
    """Equal scales on the three axes, centred on the path, at least ``_MIN_HALF_WIDTH``."""
    shown = points * np.array([1.0, 1.0, -1.0])  # north, east, up
    low, high = shown.min(axis=0), shown.max(axis=0)
    centre = 0.5 * (low + high)
    half = max(0.5 * float(np.max(high - low)), _MIN_HALF_WIDTH)
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre, strict=True):
        setter(c - half, c + half)
    ax.ticklabel_format(useOffset=False)
