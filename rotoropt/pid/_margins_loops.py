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
    from rotoropt.pid._gains import gain_layout

    index = gain_layout().index
    a, b = system.A, system.B
    state, actuator = system.state_labels.index, system.input_labels.index
    inner, outer = 1.0 / gains.inner_rate, 1.0 / gains.outer_rate

    def rate_loop(axis, rate):
        scale = 1.0 / b[state(rate), actuator({"roll": "M_x", "pitch": "M_y", "yaw": "M_z"}[axis])]
        return Loop(
            f"{axis} rate",
            rate,
            inner,
            index(f"rate_p_{axis}"),
            index(f"rate_i_{axis}"),
            index(f"rate_d_{axis}"),
            index("rate_d_tau"),
            scale,
        )

    def velocity_loop(axis, velocity, scale):
        label = {"x": "north", "y": "east", "z": "vertical"}[axis]
        return Loop(
            f"{label} velocity",
            velocity,
            outer,
            index(f"vel_p_{axis}"),
            index(f"vel_i_{axis}"),
            index(f"vel_d_{axis}"),
            index("vel_d_tau"),
            scale,
        )

    def tilt_channel(axis, actuator_name, rate, angle, velocity, position, horizontal):
        return Channel(
            actuator_name,
            (
                rate_loop(axis, rate),
                Loop(axis, angle, inner, index(f"att_p_{axis}")),
                velocity_loop(horizontal, velocity, 1.0 / a[state(velocity), state(angle)]),
                Loop(
                    {"x": "north", "y": "east"}[horizontal],
                    position,
                    outer,
                    index(f"pos_p_{horizontal}"),
                ),
            ),
            motor_lag,
        )

    return (
        tilt_channel("roll", "M_x", "p", "phi", "v", "y", "y"),
        tilt_channel("pitch", "M_y", "q", "theta", "u", "x", "x"),
        Channel(
            "M_z", (rate_loop("yaw", "r"), Loop("yaw", "psi", inner, index("att_p_yaw"))), motor_lag
        ),
        Channel(
            "T",
            (
                velocity_loop("z", "w", 1.0 / b[state("w"), actuator("T")]),
                Loop("down", "z", outer, index("pos_p_z")),
            ),
            motor_lag,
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
