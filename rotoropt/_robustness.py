"""Loop transfer functions of a cascaded PID at the hover linearisation, and their margins.

Each control channel (roll, pitch, yaw, vertical) has one actuator of the hover
linearisation with virtual inputs ``[T, M_x, M_y, M_z]`` and a chain of loops, inner
to outer, each measuring one state ``y_k``. With ``P_k(s) = y_k / u`` (the frequency
response of the linearisation, a constant of the gains) and the loop's controller

``r_{k-1} = D_k c_k (C^r_k r_k - C^f_k y_k)``,
``C^f = K_p + K_i/s + K_d s/(tau s + 1)``, ``C^r = K_p + K_i/s`` (derivative on the
measurement), ``D_k = exp(-s T_k/2)`` (the zero-order hold of a loop sampled at ``T_k``)

the loop transfer function with the inner loops closed and the outer loops open is

``L_k = D_k c_k C^f_k H_{k-1} P_k``, ``H_k = D_k c_k C^r_k H_{k-1} / (1 + L_k)``, ``H_0 = 1``,

where ``H_k = u / r_k``. The sensitivity is ``S_k = 1/(1 + L_k)`` and ``Ms_k = max |S_k|``.

Two routes compute the same loops:

* :func:`sensitivity_function` in CasADi, complex numbers split into real and imaginary
  parts, on a frequency grid, as a Function of the gain vector: differentiable, used as
  the ``Ms <= bound`` constraint of the tuner;
* :func:`loop_margins` with python-control (transfer functions, ``feedback``, a Pade
  delay and ``stability_margins``) at fixed gains: the independent report.

The channels are treated one at a time (SISO): at hover a symmetric vehicle's channels
are decoupled; products of inertia couple them weakly, which this analysis ignores.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import control
import numpy as np

__all__ = [
    "Channel",
    "Loop",
    "LoopMargins",
    "frequency_grid",
    "grid_margins",
    "hover_channels",
    "loop_margins",
    "loop_responses",
    "sensitivity_function",
]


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
    """The four channels of rotoropt's cascaded PID (:mod:`rotoropt._pid`) at hover.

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
    from ._gains import gain_layout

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


def _plant_response(system: control.StateSpace, actuator: str, output: str, omega):
    a, b, c = system.A, system.B, system.C
    j = system.input_labels.index(actuator)
    i = system.output_labels.index(output)
    n = a.shape[0]
    return np.array([c[i] @ np.linalg.solve(1j * w * np.eye(n) - a, b[:, j]) for w in omega])


# ---------------------------------------------------------------- CasADi complex arithmetic
def _mul(a, b):
    return (a[0] * b[0] - a[1] * b[1], a[0] * b[1] + a[1] * b[0])


def _inv(a):
    d = a[0] ** 2 + a[1] ** 2
    return (a[0] / d, -a[1] / d)


def _gain(gains, index):
    return 0 if index is None else gains[index]


def _pid(loop: Loop, gains, omega: np.ndarray):
    """``(C^f, C^r)`` at ``j omega`` as (re, im) pairs of CasADi row vectors."""
    kp, ki, kd = (_gain(gains, k) for k in (loop.kp, loop.ki, loop.kd))
    tau = gains[loop.tau] if isinstance(loop.tau, int) else float(loop.tau)
    w = ca.DM(omega).T
    denominator = 1 + (w * tau) ** 2
    feedback = (kp + kd * w**2 * tau / denominator, -ki / w + kd * w / denominator)
    reference = (kp + 0 * w, -ki / w)
    return feedback, reference


def _cascade(channel: Channel, system: control.StateSpace, gains, omega: np.ndarray):
    """Loop transfer functions ``L_k(j omega)`` (re, im) of a channel, inner first."""
    held = (ca.DM.ones(1, omega.size), ca.DM.zeros(1, omega.size))
    loops = []
    for loop in channel.loops:
        plant = _plant_response(system, channel.actuator, loop.output, omega)
        plant = plant / (1 + 1j * omega * channel.lag)
        delay = loop.scale * np.exp(-0.5j * omega * loop.sample_time)
        plant_delay = ca.DM(np.real(plant * delay)).T, ca.DM(np.imag(plant * delay)).T
        hold_delay = ca.DM(np.real(delay)).T, ca.DM(np.imag(delay)).T
        feedback, reference = _pid(loop, gains, omega)
        open_loop = _mul(_mul(feedback, held), plant_delay)
        loops.append(open_loop)
        sensitivity = _inv((1 + open_loop[0], open_loop[1]))
        held = _mul(_mul(_mul(reference, held), hold_delay), sensitivity)
    return loops


def sensitivity_function(
    channels: tuple[Channel, ...], system: control.StateSpace, n_gains: int, *, points: int = 120
) -> tuple[ca.Function, tuple[str, ...], dict[str, np.ndarray]]:
    """``|S_k(j omega_i)|`` of every loop on its grid, as a CasADi Function of the gains.

    Parameters
    ----------
    channels : tuple of Channel
    system : control.StateSpace
        The hover linearisation with inputs ``T, M_x, M_y, M_z`` and the states as outputs
        (:func:`rotoropt.linearize` with ``inputs="wrench"``).
    n_gains : int
        Length of the gain vector.
    points : int
        Frequencies per loop, log-spaced to the loop's Nyquist frequency.

    Returns
    -------
    (casadi.Function, labels, grids)
        ``f(gains) -> |S| (sum of points,)``; a label per entry (``"Ms roll rate @ 12.3 rad/s"``);
        the frequency grid (rad/s) of each loop by name.
    """
    gains = ca.SX.sym("gains", n_gains)
    values, labels, grids = [], [], {}
    for channel in channels:
        omega_of = {
            loop.name: frequency_grid(loop.sample_time, points=points) for loop in channel.loops
        }
        # One grid per channel (the innermost, widest one) so the cascade shares frequencies.
        omega = omega_of[channel.loops[0].name]
        for loop, open_loop in zip(
            channel.loops, _cascade(channel, system, gains, omega), strict=True
        ):
            magnitude = 1 / ca.sqrt((1 + open_loop[0]) ** 2 + open_loop[1] ** 2)
            values.append(magnitude.T)
            labels += [f"|S| {loop.name} @ {w:.3g} rad/s" for w in omega]
            grids[loop.name] = omega
    function = ca.Function("sensitivity", [gains], [ca.vertcat(*values)], ["gains"], ["S"])
    return function, tuple(labels), grids


# ---------------------------------------------------------------- python-control route
def _siso(system: control.StateSpace, j: int, i: int) -> control.TransferFunction:
    """Transfer function from input ``j`` to output ``i`` on the states that connect them.

    States not reachable from the input (or not seen by the output) through the non-zero
    pattern of ``A`` are structurally uncontrollable (unobservable); dropping them is exact
    and keeps the polynomial conversion free of cancelling pole/zero pairs at the origin.
    """
    a, b, c = system.A, system.B, system.C

    def closure(start: np.ndarray, edges: np.ndarray) -> np.ndarray:
        seen = start.copy()
        while True:
            grown = seen | np.any(edges[:, seen], axis=1)
            if np.array_equal(grown, seen):
                return seen
            seen = grown

    pattern = a != 0
    keep = closure(b[:, j] != 0, pattern) & closure(c[i] != 0, pattern.T)
    k = np.flatnonzero(keep)
    sub = control.ss(a[np.ix_(k, k)], b[np.ix_(k, [j])], c[np.ix_([i], k)], system.D[i, j])
    return control.tf(sub)


def _controller_tf(loop: Loop, gains: np.ndarray):
    s = control.tf("s")
    kp, ki, kd = (0.0 if k is None else float(gains[k]) for k in (loop.kp, loop.ki, loop.kd))
    tau = float(gains[loop.tau]) if isinstance(loop.tau, int) else float(loop.tau)
    feedback = kp + kd * s / (tau * s + 1)
    reference = control.tf([kp], [1])
    if ki != 0:
        feedback = feedback + ki / s
        reference = reference + ki / s
    num, den = control.pade(0.5 * loop.sample_time, 3)
    delay = control.tf(num, den) * loop.scale
    return (feedback * delay).minreal(), (reference * delay).minreal()


def grid_margins(omega: np.ndarray, response: np.ndarray) -> tuple[float, float, float]:
    """Gain margin, phase margin (deg) and gain crossover (rad/s) of sampled ``L(j omega)``.

    Crossings are located by linear interpolation between grid points (in log frequency,
    log magnitude and unwrapped phase). The gain margin is the smallest ``1/|L|`` where the
    phase crosses ``-180 deg (mod 360)``; the phase margin is the smallest
    ``180 + angle L`` (wrapped to ``(-180, 180]``) where ``|L|`` crosses 1; ``inf`` (and
    ``nan`` crossover) when there is no such crossing.
    """
    omega = np.asarray(omega, float)
    response = np.asarray(response, complex)
    log_w = np.log(omega)
    log_mag = np.log(np.abs(response))
    phase = np.unwrap(np.angle(response))

    def crossings(values: np.ndarray) -> list[tuple[int, float]]:
        """``(k, fraction)`` where ``values`` changes sign between ``k`` and ``k + 1``."""
        sign = np.signbit(values)
        out = []
        for k in np.flatnonzero(sign[:-1] != sign[1:]):
            out.append((int(k), float(values[k] / (values[k] - values[k + 1]))))
        return out

    def at(values: np.ndarray, k: int, f: float) -> float:
        return float(values[k] + f * (values[k + 1] - values[k]))

    gm = math.inf
    shifted = np.mod(phase + math.pi, 2 * math.pi)  # 0 at -180 deg (mod 360)
    wrapped = np.where(shifted > math.pi, shifted - 2 * math.pi, shifted)
    for k, f in crossings(wrapped):
        if abs(wrapped[k] - wrapped[k + 1]) < math.pi:  # a crossing, not a wrap jump
            gm = min(gm, math.exp(-at(log_mag, k, f)))
    pm, wc = math.inf, math.nan
    for k, f in crossings(log_mag):
        margin = math.degrees(at(phase, k, f)) + 180.0
        margin = (margin + 180.0) % 360.0 - 180.0
        if margin < pm:
            pm, wc = margin, math.exp(at(log_w, k, f))
    return gm, pm, wc


def _open_loops(channels: tuple[Channel, ...], system: control.StateSpace, gains):
    """``(loop, channel, L(s))`` of every loop with python-control, inner loops closed."""
    gains = np.asarray(gains, dtype=float)
    for channel in channels:
        j = system.input_labels.index(channel.actuator)
        held = control.tf([1], [1])
        for loop in channel.loops:
            i = system.output_labels.index(loop.output)
            plant = _siso(system, j, i)
            if channel.lag > 0:
                plant = plant * control.tf([1], [channel.lag, 1])
            feedback, reference = _controller_tf(loop, gains)
            open_loop = (feedback * held * plant).minreal()
            yield loop, channel, open_loop
            held = (reference * held * control.feedback(1, open_loop)).minreal()


def loop_responses(
    channels: tuple[Channel, ...], system: control.StateSpace, gains, omega
) -> dict[str, np.ndarray]:
    """``L_k(j omega)`` (complex, one per frequency in rad/s) of every loop, by loop name,
    from python-control (as :func:`loop_margins`), for Bode plots."""
    omega = np.asarray(omega, dtype=float)
    return {
        loop.name: np.squeeze(open_loop.frequency_response(omega).complex)
        for loop, _, open_loop in _open_loops(channels, system, gains)
    }


def loop_margins(
    channels: tuple[Channel, ...],
    system: control.StateSpace,
    gains,
    *,
    points: int = 4000,
) -> dict[str, LoopMargins]:
    """Gain and phase margins and ``Ms`` of every loop, with python-control.

    Independent of :func:`sensitivity_function`: the plant is taken as a state-space
    subsystem, the inner loops are closed with ``control.feedback``, the hold delay is a
    3rd-order Pade approximant; margins (:func:`grid_margins`) and ``Ms`` come from the
    loop's python-control frequency response on a dense grid of ``points`` frequencies.
    """
    result: dict[str, LoopMargins] = {}
    for loop, channel, open_loop in _open_loops(channels, system, gains):
        omega = np.logspace(-3, math.log10(math.pi / channel.loops[0].sample_time), points)
        response = np.squeeze(open_loop.frequency_response(omega).complex)
        # Margins read off python-control's frequency response on the dense grid
        # (polynomial root finding on high-order loops of tiny vehicles is ill-conditioned,
        # and control.stability_margins on FRD data interpolates with splines at ~0.3 s
        # per loop; the tests compare the two).
        gm, pm, wc = grid_margins(omega, response)
        ms = float(np.max(np.abs(1 / (1 + response))))
        poles = control.feedback(open_loop, 1).poles()
        # Pole/zero pairs cancelled in floating point leave residues near 0 (~1e-12 of
        # the largest pole); count a pole unstable only clearly right of that.
        stable = bool(np.all(np.real(poles) < 1e-8 * max(1.0, np.max(np.abs(poles)))))
        result[loop.name] = LoopMargins(loop.name, float(gm), float(pm), float(wc), ms, stable)
    return result
