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
The loops themselves (:class:`Loop`, :class:`Channel`, :func:`hover_channels`) are
defined in :mod:`rotoropt.pid._margins_loops` and re-exported here.
"""

from __future__ import annotations

import math

import casadi as ca
import control
import numpy as np

from rotoropt.pid._margins_loops import Channel, Loop, LoopMargins, frequency_grid, hover_channels
from rotoropt.pid._margins_loops import plant_response as _plant_response

__all__ = [
    "Channel",
    "Loop",
    "LoopMargins",
    "frequency_grid",
    "grid_margins",
    "hover_channels",
    "loop_margins",
    "loop_responses",
    "phase_crossover_gains",
    "sensitivity_function",
]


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
    pattern of ``A`` (entries above 1e-12 of its largest) are structurally uncontrollable
    (unobservable); dropping them is exact to that level and keeps the polynomial
    conversion free of cancelling pole/zero pairs at the origin.
    """
    a, b, c = system.A, system.B, system.C

    def closure(start: np.ndarray, edges: np.ndarray) -> np.ndarray:
        seen = start.copy()
        while True:
            grown = seen | np.any(edges[:, seen], axis=1)
            if np.array_equal(grown, seen):
                return seen
            seen = grown

    # Rounding-level entries are structural zeros: with rotor inertia the hover
    # linearisation couples p and q by J sum_i spin_i Omega_i, which is ~1e-16 of the
    # other entries on a balanced vehicle (hover speeds equal to rounding) and would
    # otherwise pull the other axis's states, and their cancelling poles, into the loop.
    pattern = np.abs(a) > 1e-12 * np.max(np.abs(a))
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


def _crossings(values: np.ndarray) -> list[tuple[int, float]]:
    """``(k, fraction)`` where ``values`` changes sign between ``k`` and ``k + 1``."""
    sign = np.signbit(values)
    out = []
    for k in np.flatnonzero(sign[:-1] != sign[1:]):
        out.append((int(k), float(values[k] / (values[k] - values[k + 1]))))
    return out


def _at(values: np.ndarray, k: int, f: float) -> float:
    return float(values[k] + f * (values[k + 1] - values[k]))


def phase_crossover_gains(omega: np.ndarray, response: np.ndarray) -> np.ndarray:
    """``1 / |L|`` at every frequency where the phase of sampled ``L(j omega)`` crosses
    ``-180 deg (mod 360)``, located by linear interpolation (log frequency, log magnitude,
    unwrapped phase). Entries above 1 are upward gain margins, below 1 downward ones
    (a conditionally stable loop destabilised by lowering its gain)."""
    response = np.asarray(response, complex)
    log_mag = np.log(np.abs(response))
    phase = np.unwrap(np.angle(response))
    shifted = np.mod(phase + math.pi, 2 * math.pi)  # 0 at -180 deg (mod 360)
    wrapped = np.where(shifted > math.pi, shifted - 2 * math.pi, shifted)
    return np.array(
        [
            math.exp(-_at(log_mag, k, f))
            for k, f in _crossings(wrapped)
            if abs(wrapped[k] - wrapped[k + 1]) < math.pi  # a crossing, not a wrap jump
        ]
    )


def grid_margins(omega: np.ndarray, response: np.ndarray) -> tuple[float, float, float]:
    """Gain margin, phase margin (deg) and gain crossover (rad/s) of sampled ``L(j omega)``.

    Crossings are located by linear interpolation between grid points (in log frequency,
    log magnitude and unwrapped phase). The gain margin is the smallest ``1/|L|`` where the
    phase crosses ``-180 deg (mod 360)`` (:func:`phase_crossover_gains`); the phase margin is
    the smallest ``180 + angle L`` (wrapped to ``(-180, 180]``) where ``|L|`` crosses 1;
    ``inf`` (and ``nan`` crossover) when there is no such crossing.
    """
    omega = np.asarray(omega, float)
    response = np.asarray(response, complex)
    log_w = np.log(omega)
    log_mag = np.log(np.abs(response))
    phase = np.unwrap(np.angle(response))
    gains = phase_crossover_gains(omega, response)
    gm = float(np.min(gains)) if gains.size else math.inf
    pm, wc = math.inf, math.nan
    for k, f in _crossings(log_mag):
        margin = math.degrees(_at(phase, k, f)) + 180.0
        margin = (margin + 180.0) % 360.0 - 180.0
        if margin < pm:
            pm, wc = margin, math.exp(_at(log_w, k, f))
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
