"""The loops of rotoropt's cascaded PID at the hover linearisation, as data.

A :class:`Channel` is one actuator of the wrench-input hover linearisation (``T``,
``M_x``, ``M_y``, ``M_z``) with its chain of :class:`Loop` s, inner first;
:func:`hover_channels` reads them off the PID's structure (:mod:`rotoropt.pid._law`) and the
linearisation. :mod:`rotoropt.pid._margins` turns them into loop transfer functions,
sensitivities and margins (:class:`LoopMargins`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np

__all__ = ["Channel", "Loop", "LoopMargins", "frequency_grid", "hover_channels", "plant_response"]


@dataclass(frozen=True)
class Loop:
    """One PID loop of a cascade; gains are indices into the gain vector (None: absent)."""

    name: str
    """e.g. ``"roll rate"``."""
    output: str
    """Name of the measured state of the linearisation, e.g. ``"p"``."""
    sample_time: float
    """Update period of the loop (s); its zero-order hold adds a delay of half of it."""
    kp: int | None = None
    ki: int | None = None
    kd: int | None = None
    tau: int | float = 0.0
    """Derivative filter time constant: a gain index (int) or a fixed value (float, s)."""
    scale: float = 1.0
    """``c_k``: converts the PID output into the next inner reference (or the actuator)."""


@dataclass(frozen=True)
class Channel:
    """The loops acting through one actuator of the wrench-input linearisation, inner first."""

    actuator: str
    """``"T"``, ``"M_x"``, ``"M_y"`` or ``"M_z"``."""
    loops: tuple[Loop, ...]
    lag: float = 0.0
    """Time constant (s) of a first-order actuator lag (the closed motor-speed loop), 0 for none."""


@dataclass(frozen=True)
class LoopMargins:
    """Classical margins of one loop (python-control), inner loops closed."""

    name: str
    gain_margin: float
    """Gain margin (factor, ``inf`` if the phase never crosses -180 deg)."""
    phase_margin: float
    """Phase margin (deg, ``inf`` if ``|L|`` never crosses 1)."""
    crossover: float
    """Gain-crossover frequency (rad/s, nan if none)."""
    ms: float
    """Peak sensitivity ``max |1/(1+L(jw))|`` on a dense grid."""
    stable: bool
    """True when the closed loop (this loop and the inner ones) is asymptotically stable."""

    def to_dict(self) -> dict:
        def number(v: float):
            return None if not math.isfinite(v) else float(v)

        return {
            "gain_margin": number(self.gain_margin),
            "gain_margin_db": number(20 * math.log10(self.gain_margin))
            if math.isfinite(self.gain_margin) and self.gain_margin > 0
            else None,
            "phase_margin_deg": number(self.phase_margin),
            "crossover_rad_s": number(self.crossover),
            "ms": number(self.ms),
            "stable": self.stable,
        }


def hover_channels(
    system: control.StateSpace, gains, *, motor_lag: float = 0.0
) -> tuple[Channel, ...]:
    """The four channels of rotoropt's cascaded PID (:mod:`rotoropt.pid._law`) at hover.

    Parameters
    ----------
    system : control.StateSpace
        Wrench-input hover linearisation (``linearize(vehicle, trim, inputs="wrench")``).
    gains : PidGains
        Supplies the loop rates; the loops refer to its vector by index.
    motor_lag : float, s
        Time constant of the closed motor-speed loop (0 with ideal actuators).

    Notes
    -----
    The controller works in normalised units (each loop commands an acceleration), so the
    conversion ``c_k`` into the actuator is read off the linearisation: ``1/B[rate, M]``
    (the inertia) for the rate loops, ``1/B[w, T] = -m`` for the vertical velocity loop and
    ``1/A[velocity, tilt]`` (``-1/g`` north, ``+1/g`` east) for the horizontal velocity
    loops, whose acceleration becomes a tilt reference. Euler-angle rates equal body rates
    at hover, so the attitude and position loops have ``c_k = 1``.
    """
    loops = _HoverLoops(system, 1.0 / gains.inner_rate, 1.0 / gains.outer_rate)
    b, state, actuator = system.B, system.state_labels.index, system.input_labels.index
    return (
        Channel("M_x", loops.tilt("roll", "p", "phi", "v", "y", "y"), motor_lag),
        Channel("M_y", loops.tilt("pitch", "q", "theta", "u", "x", "x"), motor_lag),
        Channel(
            "M_z",
            (loops.rate("yaw", "r"), Loop("yaw", "psi", loops.inner, loops.index("att_p_yaw"))),
            motor_lag,
        ),
        Channel(
            "T",
            (
                loops.velocity("z", "w", 1.0 / b[state("w"), actuator("T")]),
                Loop("down", "z", loops.outer, loops.index("pos_p_z")),
            ),
            motor_lag,
        ),
    )


class _HoverLoops:
    """Builds the PID's loops at hover: each names its gains by index in the gain vector
    and takes its conversion ``c_k`` from the wrench-input linearisation ``system``."""

    def __init__(self, system: control.StateSpace, inner: float, outer: float) -> None:
        from rotoropt.pid._gains import gain_layout

        self.index = gain_layout().index
        self.a, self.b = system.A, system.B
        self.state, self.actuator = system.state_labels.index, system.input_labels.index
        self.inner, self.outer = inner, outer

    def rate(self, axis: str, rate: str) -> Loop:
        moment = {"roll": "M_x", "pitch": "M_y", "yaw": "M_z"}[axis]
        scale = 1.0 / self.b[self.state(rate), self.actuator(moment)]
        index = self.index
        return Loop(
            f"{axis} rate",
            rate,
            self.inner,
            index(f"rate_p_{axis}"),
            index(f"rate_i_{axis}"),
            index(f"rate_d_{axis}"),
            index("rate_d_tau"),
            scale,
        )

    def velocity(self, axis: str, velocity: str, scale: float) -> Loop:
        label = {"x": "north", "y": "east", "z": "vertical"}[axis]
        index = self.index
        return Loop(
            f"{label} velocity",
            velocity,
            self.outer,
            index(f"vel_p_{axis}"),
            index(f"vel_i_{axis}"),
            index(f"vel_d_{axis}"),
            index("vel_d_tau"),
            scale,
        )

    def tilt(self, axis, rate, angle, velocity, position, horizontal) -> tuple[Loop, ...]:
        """The roll or pitch chain: rate, angle, horizontal velocity (whose acceleration
        becomes a tilt reference), position."""
        scale = 1.0 / self.a[self.state(velocity), self.state(angle)]
        return (
            self.rate(axis, rate),
            Loop(axis, angle, self.inner, self.index(f"att_p_{axis}")),
            self.velocity(horizontal, velocity, scale),
            Loop(
                {"x": "north", "y": "east"}[horizontal],
                position,
                self.outer,
                self.index(f"pos_p_{horizontal}"),
            ),
        )


def frequency_grid(sample_time: float, *, points: int = 120, lowest: float = 0.05) -> np.ndarray:
    """Log-spaced frequencies (rad/s) from ``lowest`` to the Nyquist frequency ``pi / T``."""
    return np.logspace(math.log10(lowest), math.log10(math.pi / sample_time), points)


def plant_response(system: control.StateSpace, actuator: str, output: str, omega):
    """``y / u (j omega)`` (complex, per frequency in rad/s) of the linearisation."""
    a, b, c = system.A, system.B, system.C
    j = system.input_labels.index(actuator)
    i = system.output_labels.index(output)
    n = a.shape[0]
    return np.array([c[i] @ np.linalg.solve(1j * w * np.eye(n) - a, b[:, j]) for w in omega])
