"""Figures of the tune_pid study: the steps flown with default and tuned gains, and the
loop frequency responses at hover before and after (python-control)."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from rotoropt.pid import loop_responses

STEPS = (
    ("north", (1.0, 0.0, 0.0), 0.0),
    ("up", (0.0, 0.0, -1.0), 0.0),
    ("yaw", (0.0, 0.0, 0.0), math.pi / 2),
)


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
