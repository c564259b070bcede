"""Experiment design: a multisine excitation reference and the errors it would give.

:func:`excitation` returns a reference (for :func:`rotoropt.fly`) whose north, east and
down positions and yaw are each a sum of sines with Schroeder phases on interleaved
harmonics of ``1 / duration`` (no two axes share a frequency, so their effects are
separable), faded in and out with a quintic smoothstep so the flight starts and ends in
hover. The amplitudes are scaled so that the demand (:func:`rotoropt.references._demand`)
stays within the tilt and thrust limits: the horizontal axes excite roll and pitch, the
vertical axis the collective, yaw the yaw axis.

:func:`expected_errors` flies the reference on the nominal vehicle and evaluates the
Fisher information of :func:`rotoropt.identification.identify` at the true values: the
standard errors a real flight along it would give, before flying (the Cramer-Rao bound
for the given sensor noise, with the wind's effect not included).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rotoropt.physics._rigid_body import N_BODY_STATES
from rotoropt.references._curves import ReferenceSamples
from rotoropt.references._demand import THRUST_LIMIT, reference_demand

__all__ = ["Multisine", "excitation", "expected_errors"]

_AXES = 4  # north, east, down, yaw


def _smoothstep(x):
    """Quintic smoothstep on [0, 1] and its first two derivatives (per unit x)."""
    x = np.clip(x, 0.0, 1.0)
    return (
        x**3 * (10 - 15 * x + 6 * x**2),
        30 * x**2 * (1 - x) ** 2,
        60 * x * (1 - x) * (1 - 2 * x),
    )


@dataclass(frozen=True)
class Multisine:
    """Sums of sines on north, east, down (m) and yaw (rad) around a hover point."""

    name: str
    centre: tuple[float, float, float]
    """NED m, the hover point."""
    frequencies: tuple[tuple[float, ...], ...]
    """Hz, per axis (north, east, down, yaw)."""
    amplitudes: tuple[tuple[float, ...], ...]
    """m (rad for yaw), per axis and frequency."""
    phases: tuple[tuple[float, ...], ...]
    duration: float
    """s; the fade-out ends here."""
    fade: float
    """s of fade-in and fade-out."""
    step_from: tuple | None = None
    step_to: tuple | None = None

    def _axis(self, k: int, t: np.ndarray):
        w = 2 * np.pi * np.asarray(self.frequencies[k])[:, None]
        a = np.asarray(self.amplitudes[k])[:, None]
        phase = w * t[None, :] + np.asarray(self.phases[k])[:, None]
        s = np.sum(a * np.sin(phase), 0)
        ds = np.sum(a * w * np.cos(phase), 0)
        dds = -np.sum(a * w**2 * np.sin(phase), 0)
        e_in, de_in, dde_in = _smoothstep(t / self.fade)
        e_out, de_out, dde_out = _smoothstep((self.duration - t) / self.fade)
        e = e_in * e_out
        de = de_in * e_out / self.fade - e_in * de_out / self.fade
        dde = (
            dde_in * e_out / self.fade**2
            - 2 * de_in * de_out / self.fade**2
            + e_in * dde_out / self.fade**2
        )
        return e * s, de * s + e * ds, dde * s + 2 * de * ds + e * dds

    def sample(self, time) -> ReferenceSamples:
        t = np.atleast_1d(np.asarray(time, dtype=float))
        axes = [self._axis(k, t) for k in range(_AXES)]
        position = np.column_stack([axes[k][0] for k in range(3)]) + np.asarray(self.centre)
        velocity = np.column_stack([axes[k][1] for k in range(3)])
        acceleration = np.column_stack([axes[k][2] for k in range(3)])
        yaw = axes[3][0]
        wrapped = np.pi - np.mod(np.pi - yaw, 2 * np.pi)
        return ReferenceSamples(t, position, velocity, acceleration, wrapped, axes[3][1])


def excitation(
    vehicle,
    *,
    duration: float = 60.0,
    band: tuple[float, float] = (0.2, 1.5),
    tilt_limit: float = math.radians(20.0),
    thrust_limit: float = THRUST_LIMIT,
    yaw_amplitude: float = math.radians(30.0),
    centre=(0.0, 0.0, -2.0),
    fade: float = 2.0,
) -> Multisine:
    """A multisine reference that excites roll, pitch, collective and yaw within limits.

    Parameters
    ----------
    vehicle : Vehicle, Model, preset name or path
    duration : float, s
    band : (float, float), Hz
        Lowest and highest excitation frequency. Each axis gets every fourth harmonic
        of ``1 / duration`` in the band, offset by its index.
    tilt_limit : float, rad
        The largest tilt the reference may ask for (drag neglected), 20 deg.
    thrust_limit : float
        Share of full thrust it may ask for.
    yaw_amplitude : float, rad
        Peak of the yaw multisine.
    """
    from rotoropt.model._resolve import as_model

    model = as_model(vehicle)
    if not (isinstance(duration, int | float) and duration > 4 * fade > 0):
        raise ValueError(f"duration = {duration!r} s: must exceed four fades ({4 * fade} s)")
    freqs, amps, phases = _spectrum(duration, band, yaw_amplitude)

    def build(gain: float) -> Multisine:
        scaled = [tuple(gain * a) for a in amps[:3]] + [tuple(amps[3])]
        return Multisine(
            "excitation", tuple(float(c) for c in centre), tuple(freqs), tuple(scaled),
            tuple(phases), float(duration), float(fade),
        )  # fmt: skip

    # The demand grows with the gain; bisect for the largest gain within the limits.
    def feasible(gain: float) -> bool:
        demand = reference_demand(
            model, build(gain), duration, tilt_limit=tilt_limit, thrust_limit=thrust_limit
        )
        return demand.feasible

    lo, hi = 0.0, 1.0
    while feasible(hi):
        lo, hi = hi, 2 * hi
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if feasible(mid) else (lo, mid)
    return build(lo)


def _spectrum(duration: float, band, yaw_amplitude: float):
    """Per axis (north, east, down, yaw): frequencies (Hz), relative amplitudes (yaw's in
    rad) and Schroeder phases, every fourth harmonic of ``1 / duration`` in ``band``."""
    low, high = (float(b) for b in band)
    if not 0 < low < high:
        raise ValueError(f"band = {band!r}: must be (low, high) Hz with 0 < low < high")
    base = 1.0 / duration
    harmonics = np.arange(max(1, math.ceil(low / base)), math.floor(high / base) + 1)
    if harmonics.size < 2 * _AXES:
        raise ValueError(
            f"band = {band!r} with duration {duration} s holds {harmonics.size} harmonics of "
            f"{base:.3g} Hz; at least {2 * _AXES} are needed (longer flight or wider band)"
        )
    freqs, amps, phases = [], [], []
    for k in range(_AXES):
        h = harmonics[k::_AXES] * base
        n = h.size
        # Schroeder phases keep the peak of a flat multisine near sqrt(2 n) of one sine.
        phase = -np.pi * np.arange(n) * (np.arange(n) + 1) / n
        # Equal acceleration per sine for positions (amplitude ~ 1 / f^2), equal rate for
        # yaw (~ 1 / f): equal angles would ask the fastest sines for rates the yaw
        # authority (a rotor-torque difference) cannot give.
        weight = (h[0] / h) ** 2 if k < 3 else h[0] / h
        freqs.append(tuple(h))
        phases.append(tuple(phase))
        amps.append(weight)
    amps[3] = amps[3] * yaw_amplitude / np.max(np.abs(_peak(freqs[3], amps[3], phases[3])))
    return freqs, amps, phases


def _peak(freqs, amps, phases) -> np.ndarray:
    t = np.linspace(0, 1 / freqs[0], 2000)
    w = 2 * np.pi * np.asarray(freqs)[:, None]
    return np.sum(np.asarray(amps)[:, None] * np.sin(w * t + np.asarray(phases)[:, None]), 0)


def expected_errors(
    vehicle,
    reference,
    fit=("k_thrust", "k_torque", "inertia"),
    *,
    duration: float,
    noise,
    rate: float = 100.0,
    segment: float = 0.25,
) -> dict[str, float]:
    """Standard errors (SI units) that :func:`identify` would report for a flight along
    ``reference`` with sensor noise ``noise`` (:class:`~rotoropt.SensorNoise`), from the
    Fisher information at the vehicle's own values (no flight data needed)."""
    from rotoropt.disturbances._models import SensorNoise
    from rotoropt.sim._fly import fly

    from ._fit import information, initial_nodes
    from ._identify import prepare
    from ._readers import log_from_flight

    if not isinstance(noise, SensorNoise):
        raise ValueError(f"noise = {noise!r}: expected a rotoropt.SensorNoise")
    std = noise.std
    if not np.all(std > 0):
        raise ValueError(f"noise = {noise!r}: every standard deviation must be > 0")
    flight = fly(vehicle, reference, duration=duration)
    log = log_from_flight(flight, rate=rate)
    model, log, fitted, shots = prepare(vehicle, log, fit, model=None, motors=None, segment=segment)
    z = fitted.nominal / fitted.scale
    nodes = initial_nodes(shots, z, np.zeros(shots.data.shape[1]))
    sigma = np.concatenate(
        [std, np.full(shots.data.shape[1] - N_BODY_STATES, 1.0)]
    )  # unlogged: unused
    no_prior = np.full(len(fitted), np.inf)
    fisher, _ = information(shots, fitted, nodes, fitted.nominal, sigma, no_prior)
    covariance = np.linalg.pinv(fisher, hermitian=True)
    errors = np.sqrt(np.clip(np.diag(covariance), 0, None)) * fitted.scale
    return dict(zip(fitted.names, errors.tolist(), strict=True))
