"""Margins of the closed cascade at the plant input: loop-at-a-time and the MIMO disk margin.

The whole PID at the hover linearisation is one linear controller ``u = -K(s) y`` from the
measured states to the four actuators ``[T, M_x, M_y, M_z]`` of the wrench-input
linearisation. For a channel with loops ``k = 1..m`` (inner first; :mod:`rotoropt.pid._margins`)

``K_c(s) = sum_k  D_k c_k C^f_k  prod_{j<k} D_j c_j C^r_j``  acting on ``y_k``.

With the plant ``P(s) = C (sI - A)^-1 B / (lag s + 1)`` the loop broken at the plant input
is ``L(s) = K(s) P(s)`` (4 x 4) and the input sensitivity ``S = (I + L)^-1``. Breaking
one actuator channel ``i`` with all other loops closed (Skogestad & Postlethwaite,
*Multivariable Feedback Control*, 2nd ed., sec. 9.3) leaves the SISO loop

``l_i = L_ii - L_ir (I + L_rr)^-1 L_ri``,  and  ``S_ii = 1 / (1 + l_i)``,

so its peak sensitivity is ``Ms_i = max |S_ii|`` and its gain and phase margins are those of
``l_i = 1/S_ii - 1``. The balanced disk margin of the loop is ``alpha_i = 1 / max|S_ii - 1/2|``
(Seiler, Packard & Gahinet, "An introduction to disk margins", IEEE CSM 2020); for the
simultaneous, independent perturbation of all four inputs it is ``1 / mu(S - I/2)`` with a
diagonal complex uncertainty. ``mu`` is bounded above by the D-scaled largest singular value
(convex in the log scales), so the MIMO disk margin reported is a guaranteed lower bound; it
is exact when the channels are decoupled.

:func:`input_loop_function` is the CasADi route (complex numbers as real pairs, exact
delays ``exp(-s T/2)``, a Function of the gain vector, used as the tuner's ``Ms`` bound and for
the report); the tests check it against python-control's interconnection of the same loops
(Pade delays, ``feedback``) and its margins of the broken loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import control
import numpy as np
from scipy.optimize import minimize

from rotoropt.pid._margins import _pid, grid_margins, phase_crossover_gains
from rotoropt.pid._margins_loops import Channel, frequency_grid

__all__ = [
    "InputMargins",
    "disk_margin_mimo",
    "input_loop_function",
    "input_margins",
    "input_sensitivity",
    "input_sensitivity_function",
]

_ORDER = ("T", "M_x", "M_y", "M_z")
_RESIDUE = 1e-10
_NAMES = {"T": "collective", "M_x": "roll", "M_y": "pitch", "M_z": "yaw"}


def _actuators(channels: tuple[Channel, ...]) -> list[Channel]:
    by_actuator = {c.actuator: c for c in channels}
    if set(by_actuator) != set(_ORDER):
        raise ValueError(
            f"the cascade needs one channel per actuator {_ORDER}, got {sorted(by_actuator)}"
        )
    return [by_actuator[a] for a in _ORDER]


def _plant(system: control.StateSpace, lag: float, omega: np.ndarray) -> np.ndarray:
    """``P(j omega)`` (points, n_states, 4), actuators in :data:`_ORDER`."""
    a, b, c = system.A, system.B, system.C
    columns = [system.input_labels.index(name) for name in _ORDER]
    n = a.shape[0]
    out = np.empty((omega.size, c.shape[0], 4), complex)
    for k, w in enumerate(omega):
        out[k] = c @ np.linalg.solve(1j * w * np.eye(n) - a, b[:, columns]) / (1 + 1j * w * lag)
    # A symmetric vehicle's hover linearisation decouples the channels, up to rounding
    # residues (~1e-16 of each output's largest response): set those to exact zeros, so that
    # the CasADi expressions keep the channels' structure (the inverse of a diagonal
    # I + L costs four divisions instead of an 8 x 8 solve). Real couplings (products of
    # inertia, uneven arms) are many orders larger and stay.
    peak = np.max(np.abs(out), axis=0)  # (n_states, 4)
    out[:, peak <= _RESIDUE * np.max(peak, axis=1, keepdims=True)] = 0.0
    return out


def _loop_pairs(channels, system, gains, omega):
    """``L(j omega)`` as (re, im) lists of 4 x 4 CasADi matrices, one per frequency."""
    ordered = _actuators(channels)
    plant = _plant(system, ordered[0].lag, omega)
    rows_re, rows_im = [], []
    for channel in ordered:
        held = (ca.DM.ones(1, omega.size), ca.DM.zeros(1, omega.size))
        row_re, row_im = 0, 0
        for loop in channel.loops:
            delay = loop.scale * np.exp(-0.5j * omega * loop.sample_time)
            d = (ca.DM(np.real(delay)).T, ca.DM(np.imag(delay)).T)
            feedback, reference = _pid(loop, gains, omega)
            gain = _mul(_mul(feedback, held), d)  # this loop's path from y_k to u (1, points)
            i = system.output_labels.index(loop.output)
            p_re, p_im = ca.DM(np.real(plant[:, i, :])), ca.DM(np.imag(plant[:, i, :]))
            # (points, 4): gain (per frequency) times the row of P from the actuators to y_k
            row_re = row_re + ca.repmat(gain[0].T, 1, 4) * p_re - ca.repmat(gain[1].T, 1, 4) * p_im
            row_im = row_im + ca.repmat(gain[0].T, 1, 4) * p_im + ca.repmat(gain[1].T, 1, 4) * p_re
            held = _mul(_mul(reference, held), d)
        rows_re.append(row_re)
        rows_im.append(row_im)
    return rows_re, rows_im


def _mul(a, b):
    return (a[0] * b[0] - a[1] * b[1], a[0] * b[1] + a[1] * b[0])


def input_loop_function(
    channels: tuple[Channel, ...], system: control.StateSpace, n_gains: int, omega: np.ndarray
) -> ca.Function:
    """``gains -> (Re L, Im L)``, each (points, 16): ``L(j omega)`` row-major per frequency.

    Parameters
    ----------
    channels : tuple of Channel
        The cascade (:func:`rotoropt.pid._margins.hover_channels`), one channel per actuator.
    system : control.StateSpace
        Wrench-input hover linearisation, states as outputs.
    n_gains : int
    omega : (points,) rad/s
    """
    gains = ca.SX.sym("gains", n_gains)
    rows_re, rows_im = _loop_pairs(channels, system, gains, np.asarray(omega, float))
    re = ca.horzcat(*rows_re)  # (points, 16): row i of L occupies columns 4i..4i+3
    im = ca.horzcat(*rows_im)
    return ca.Function("input_loop", [gains], [re, im], ["gains"], ["L_re", "L_im"])


def _structure(channels, system, n_gains: int, omega: np.ndarray) -> np.ndarray:
    """(16,) bool: the entries of ``L`` (row-major) that are not structurally zero."""
    re, im = input_loop_function(channels, system, n_gains, omega[:1])(ca.SX.sym("g", n_gains))
    return np.array([not (re[0, k].is_zero() and im[0, k].is_zero()) for k in range(16)])


def _sensitivity_at(structure: np.ndarray) -> ca.Function:
    """``(Re L, Im L) (16,) -> |S_ii| (4,)`` at one frequency, ``L`` row-major; the entries
    the hover linearisation leaves structurally zero stay zero, so a decoupled vehicle
    costs four divisions."""
    re, im = ca.SX.sym("L_re", 16), ca.SX.sym("L_im", 16)
    zero = ca.SX(0)
    lr = ca.reshape(ca.vertcat(*[re[k] if structure[k] else zero for k in range(16)]), 4, 4).T
    li = ca.reshape(ca.vertcat(*[im[k] if structure[k] else zero for k in range(16)]), 4, 4).T
    # The complex inverse through its real embedding [[R, -I], [I, R]].
    embedded = ca.blockcat([[ca.DM.eye(4) + lr, -li], [li, ca.DM.eye(4) + lr]])
    inverse = ca.solve(embedded, ca.DM.eye(8))
    values = [ca.sqrt(inverse[i, i] ** 2 + inverse[i + 4, i] ** 2) for i in range(4)]
    return ca.Function("input_sensitivity_at", [re, im], [ca.vertcat(*values)])


def input_sensitivity(
    channels: tuple[Channel, ...],
    system: control.StateSpace,
    gains: ca.MX,
    *,
    points: int = 120,
) -> tuple[ca.MX, tuple[str, ...], np.ndarray]:
    """``|S_ii(j omega)|`` of the four actuator channels as an MX expression of ``gains``.

    ``S = (I + L)^-1`` at the plant input with the whole cascade closed; ``S_ii`` is the
    sensitivity of channel ``i`` broken alone. ``L(j omega)`` is evaluated on MX row
    vectors over the frequency grid (one node per operation for the whole grid) and the
    inverse is written once for one frequency and mapped, so its Jacobian builds in
    milliseconds (one scalar SX graph per frequency took 1.5 - 3 s for the tuner's 16
    directions). Returns the expression (4 points,) (channel-major), one label per entry
    and the frequency grid (rad/s, to the inner loop's Nyquist frequency).
    """
    omega = frequency_grid(min(c.loops[0].sample_time for c in channels), points=points)
    rows_re, rows_im = _loop_pairs(channels, system, gains, omega)
    re = ca.horzcat(*rows_re)  # (points, 16): row i of L occupies columns 4i..4i+3
    im = ca.horzcat(*rows_im)
    structure = _structure(channels, system, gains.numel(), omega)
    at = _sensitivity_at(structure).map(omega.size)
    labels = tuple(f"|S_in| {_NAMES[a]} @ {w:.3g} rad/s" for a in _ORDER for w in omega)
    return ca.vec(at(re.T, im.T).T), labels, omega  # (points, 4) -> channel-major


def input_sensitivity_function(
    channels: tuple[Channel, ...], system: control.StateSpace, n_gains: int, *, points: int = 120
) -> tuple[ca.Function, tuple[str, ...], np.ndarray]:
    """:func:`input_sensitivity` as a CasADi Function ``gains (n_gains,) -> (4 points,)``,
    with its labels and frequency grid."""
    gains = ca.MX.sym("gains", n_gains)
    out, labels, omega = input_sensitivity(channels, system, gains, points=points)
    return ca.Function("input_sensitivity", [gains], [out], ["gains"], ["S"]), labels, omega


@dataclass(frozen=True)
class InputMargins:
    """Margins of one actuator channel broken at the plant input, all other loops closed."""

    channel: str
    """``"collective"``, ``"roll"``, ``"pitch"`` or ``"yaw"``."""
    ms: float
    """``max |S_ii|``."""
    gain_margin: float
    """Upward gain margin, factor > 1: the smallest ``1/|l_i|`` above 1 at a -180 deg
    crossing (``inf`` if none)."""
    gain_margin_lower: float
    """Downward gain margin, factor < 1: the largest ``1/|l_i|`` below 1 at a -180 deg
    crossing (0 if none). The cascade's integrators make the broken loop conditionally
    stable, so lowering the gain by this factor destabilises it."""
    phase_margin: float
    """deg (``inf`` if ``|l_i|`` never crosses 1)."""
    crossover: float
    """rad/s (nan if none)."""
    disk_margin: float
    """Balanced disk margin ``alpha = 1 / max |S_ii - 1/2|``."""

    @property
    def disk_gain_margin(self) -> float:
        """Gain factor the disk guarantees: ``(2 + alpha) / (2 - alpha)`` (inf if alpha >= 2)."""
        return _disk_gain(self.disk_margin)

    @property
    def disk_phase_margin(self) -> float:
        """Phase (deg) the disk guarantees: ``2 atan(alpha / 2)``."""
        return math.degrees(2 * math.atan(self.disk_margin / 2))

    def to_dict(self) -> dict:
        def number(v: float):
            return None if not math.isfinite(v) else float(v)

        return {
            "ms": number(self.ms),
            "gain_margin": number(self.gain_margin),
            "gain_margin_db": number(20 * math.log10(self.gain_margin))
            if math.isfinite(self.gain_margin) and self.gain_margin > 0
            else None,
            "gain_margin_lower": number(self.gain_margin_lower),
            "phase_margin_deg": number(self.phase_margin),
            "crossover_rad_s": number(self.crossover),
            "disk_margin": number(self.disk_margin),
            "disk_gain_margin": number(self.disk_gain_margin),
            "disk_phase_margin_deg": number(self.disk_phase_margin),
        }


def _disk_gain(alpha: float) -> float:
    return math.inf if alpha >= 2 else (2 + alpha) / (2 - alpha)


def disk_margin_mimo(sensitivity: np.ndarray) -> float:
    """Multi-loop balanced disk margin ``1 / max_w mu(S(jw) - I/2)`` (a lower bound).

    ``sensitivity`` (points, n, n) complex. ``mu`` with independent complex scalar
    perturbations per channel is bounded above by ``min_D sigma_max(D M D^-1)`` over positive
    diagonal ``D``, a convex problem in ``log D`` (solved by BFGS from ``D = I``), so the
    margin returned is never larger than the true one; for a diagonal ``S`` it is exact.
    """
    balanced = np.asarray(sensitivity, complex) - 0.5 * np.eye(sensitivity.shape[1])
    n = balanced.shape[1]
    unscaled = np.linalg.norm(balanced, 2, axis=(1, 2))
    # mu >= max_i |M_ii| (a perturbation in one channel alone), so the worst frequency has
    # an unscaled bound at least that high; scale frequencies from the worst unscaled bound
    # down, and stop once no unscaled bound can beat the best scaled one found.
    worst = float(np.max(np.abs(np.diagonal(balanced, axis1=1, axis2=2))))
    for k in np.argsort(unscaled)[::-1]:
        if unscaled[k] <= worst:
            break

        def scaled(log_d, m=balanced[k]):
            d = np.exp(np.concatenate([[0.0], log_d]))
            return np.linalg.norm(d[:, None] * m / d[None, :], 2)

        worst = max(worst, minimize(scaled, np.zeros(n - 1), method="Nelder-Mead").fun)
    return 1.0 / worst


def input_margins(
    channels: tuple[Channel, ...], system: control.StateSpace, gains, *, points: int = 2000
) -> tuple[dict[str, InputMargins], float]:
    """Loop-at-a-time margins of each actuator channel and the MIMO input disk margin.

    Returns ``({channel: InputMargins}, alpha_mimo)`` from the CasADi route on ``points``
    log-spaced frequencies up to the inner loop's Nyquist frequency (``1e-3`` rad/s upward,
    so the slow integrators' crossings are on the grid).
    """
    gains = np.asarray(gains, float)
    nyquist = math.pi / min(c.loops[0].sample_time for c in channels)
    omega = np.logspace(-3, math.log10(nyquist), points)
    # The same expressions as the tuner's Function, on numbers (DM) rather than symbols.
    rows_re, rows_im = _loop_pairs(channels, system, ca.DM(gains), omega)
    re = np.stack([np.asarray(r, float) for r in rows_re], axis=1)  # (points, 4, 4)
    im = np.stack([np.asarray(r, float) for r in rows_im], axis=1)
    big_l = re + 1j * im
    sensitivity = np.linalg.inv(np.eye(4) + big_l)
    out = {}
    for i, actuator in enumerate(_ORDER):
        s_ii = sensitivity[:, i, i]
        broken = 1 / s_ii - 1
        _, pm, wc = grid_margins(omega, broken)
        crossings = phase_crossover_gains(omega, broken)
        up, down = crossings[crossings > 1], crossings[crossings < 1]
        out[_NAMES[actuator]] = InputMargins(
            _NAMES[actuator],
            float(np.max(np.abs(s_ii))),
            float(np.min(up)) if up.size else math.inf,
            float(np.max(down)) if down.size else 0.0,
            pm,
            wc,
            float(1 / np.max(np.abs(s_ii - 0.5))),
        )
    return out, disk_margin_mimo(sensitivity)
