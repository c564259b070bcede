"""Wind, turbulence, faults, model mismatch and sensor noise as sampled time series.

Nothing here computes physics. :meth:`Disturbances.sample` turns a description into
arrays the closed loop feeds to the model's Functions: the wind velocity (NED m/s)
for ``dynamics_*_wind``, the plant parameter vector ``p`` per step for
``dynamics_*_param`` (mismatch and rotor faults applied), the rotor health the
controller's allocation uses, and additive measurement noise on the 12 states.

Random numbers come only from ``np.random.default_rng`` seeded with
:attr:`Disturbances.seed` (one independent stream for turbulence and one for noise,
so switching noise on does not change the turbulence), never from numpy's global state.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rotoropt._util.checks import number, vector3
from rotoropt._util.checks import times as _times
from rotoropt.disturbances._dryden import Turbulence
from rotoropt.model._parameters import ParameterLayout
from rotoropt.physics._rigid_body import N_BODY_STATES

__all__ = [
    "Gust",
    "Turbulence",
    "RotorFault",
    "Mismatch",
    "SensorNoise",
    "Disturbances",
    "DisturbanceSamples",
]

_INERTIA_NAMES = ("I_xx", "I_yy", "I_zz", "I_xy", "I_xz", "I_yz")


@dataclass(frozen=True)
class Gust:
    """A (1 - cos) gust: ``0.5 amplitude (1 - cos(2 pi (t - start) / duration))``.

    Non-zero only for ``start <= t <= start + duration``; it peaks at ``amplitude``
    halfway through.
    """

    amplitude: tuple[float, float, float]
    """(3,) peak wind velocity, NED m/s."""
    start: float = 0.0
    """s."""
    duration: float = 1.0
    """s, > 0."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "amplitude", vector3(self.amplitude, "Gust.amplitude"))
        object.__setattr__(self, "start", number(self.start, "Gust.start"))
        duration = number(self.duration, "Gust.duration", minimum=0.0, strict=True)
        object.__setattr__(self, "duration", duration)

    def wind(self, time: np.ndarray) -> np.ndarray:
        """Gust velocity (N, 3) NED m/s at ``time`` (N,) s."""
        phase = (time - self.start) / self.duration
        inside = (phase >= 0.0) & (phase <= 1.0)
        shape = np.where(inside, 0.5 * (1.0 - np.cos(2.0 * np.pi * phase)), 0.0)
        return shape[:, None] * np.asarray(self.amplitude)


@dataclass(frozen=True)
class RotorFault:
    """From ``t >= at`` on, rotor ``rotor`` gives only ``effectiveness`` of its thrust."""

    rotor: int
    """0-based rotor index."""
    at: float = 0.0
    """s."""
    effectiveness: float = 0.0
    """In [0, 1]: 1 healthy, 0 failed; scales ``k_thrust[rotor]`` and ``k_torque[rotor]``."""

    def __post_init__(self) -> None:
        if isinstance(self.rotor, bool) or int(self.rotor) != self.rotor or self.rotor < 0:
            raise ValueError(f"RotorFault.rotor must be an integer >= 0, got {self.rotor!r}")
        object.__setattr__(self, "rotor", int(self.rotor))
        object.__setattr__(self, "at", number(self.at, "RotorFault.at"))
        effectiveness = number(self.effectiveness, "RotorFault.effectiveness")
        if not 0.0 <= effectiveness <= 1.0:
            raise ValueError(
                f"RotorFault.effectiveness must be in [0, 1], got {self.effectiveness!r}"
            )
        object.__setattr__(self, "effectiveness", effectiveness)


@dataclass(frozen=True)
class Mismatch:
    """The plant differs from the controller's model by these factors (> 0)."""

    mass_scale: float = 1.0
    inertia_scale: float = 1.0
    """Scales all six inertia entries."""
    k_thrust_scale: float = 1.0
    """Scales every rotor's thrust coefficient."""

    def __post_init__(self) -> None:
        for name in ("mass_scale", "inertia_scale", "k_thrust_scale"):
            value = number(getattr(self, name), f"Mismatch.{name}", minimum=0.0, strict=True)
            object.__setattr__(self, name, value)


@dataclass(frozen=True)
class SensorNoise:
    """Standard deviations of white Gaussian noise added to the measured states (>= 0)."""

    position: float = 0.0
    """m, on x, y, z."""
    velocity: float = 0.0
    """m/s, on the body velocity u, v, w."""
    attitude: float = 0.0
    """rad, on phi, theta, psi."""
    rates: float = 0.0
    """rad/s, on p, q, r."""

    def __post_init__(self) -> None:
        for name in ("position", "velocity", "attitude", "rates"):
            value = number(getattr(self, name), f"SensorNoise.{name}", minimum=0.0)
            object.__setattr__(self, name, value)

    @property
    def std(self) -> np.ndarray:
        """(12,) standard deviation per state, in state order."""
        return np.repeat([self.position, self.velocity, self.attitude, self.rates], 3)


@dataclass(frozen=True)
class DisturbanceSamples:
    """Disturbances sampled at N times, for a vehicle with n rotors and n_p parameters."""

    wind: np.ndarray
    """(N, 3) NED m/s: constant + gust + turbulence."""
    parameters: np.ndarray
    """(N, n_p) plant parameter vector per step (mismatch and faults applied)."""
    rotor_health: np.ndarray
    """(N, n) effectiveness in force, 1 healthy, 0 failed."""
    noise: np.ndarray
    """(N, 12) additive measurement noise on the rigid-body states."""


@dataclass(frozen=True)
class Disturbances:
    """Everything that perturbs a flight; the default is a calm, nominal flight."""

    wind: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """(3,) constant wind velocity, NED m/s."""
    gust: Gust | None = None
    turbulence: Turbulence | None = None
    """Dryden turbulence; its axes (and by default its airspeed) follow ``wind``."""
    faults: tuple[RotorFault, ...] = field(default=())
    mismatch: Mismatch | None = None
    noise: SensorNoise | None = None
    seed: int = 0
    """Seed of ``np.random.default_rng`` (an integer >= 0)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "wind", vector3(self.wind, "Disturbances.wind"))
        for name, kind in (
            ("gust", Gust),
            ("turbulence", Turbulence),
            ("mismatch", Mismatch),
            ("noise", SensorNoise),
        ):
            value = getattr(self, name)
            if value is not None and not isinstance(value, kind):
                raise ValueError(
                    f"Disturbances.{name} must be a {kind.__name__} or None, got {value!r}"
                )
        faults = (self.faults,) if isinstance(self.faults, RotorFault) else tuple(self.faults)
        for fault in faults:
            if not isinstance(fault, RotorFault):
                raise ValueError(f"Disturbances.faults must hold RotorFault, got {fault!r}")
        object.__setattr__(self, "faults", faults)
        if isinstance(self.seed, bool) or int(self.seed) != self.seed or self.seed < 0:
            raise ValueError(f"Disturbances.seed must be an integer >= 0, got {self.seed!r}")
        object.__setattr__(self, "seed", int(self.seed))
        if self.turbulence is not None:
            self.turbulence.frame(self.wind)  # a calm mean wind needs airspeed and heading

    def sample(self, time: np.ndarray, layout: ParameterLayout) -> DisturbanceSamples:
        """Sample at ``time`` (N,) s (non-decreasing) for a vehicle's parameter ``layout``.

        Several faults on one rotor multiply their effectiveness once in force.
        The same seed gives the same samples.
        """
        t = _times(time)
        if np.any(np.diff(t) < 0):
            raise ValueError("time must be non-decreasing")
        n, n_rotors = len(t), layout.n_rotors
        for fault in self.faults:
            if fault.rotor >= n_rotors:
                raise ValueError(
                    f"RotorFault.rotor = {fault.rotor} is out of range for a vehicle with "
                    f"{n_rotors} rotors (0-based, 0..{n_rotors - 1})"
                )
        turbulence_stream, noise_stream = np.random.SeedSequence(self.seed).spawn(2)

        wind = np.tile(np.asarray(self.wind), (n, 1))
        if self.gust is not None:
            wind += self.gust.wind(t)
        if self.turbulence is not None:
            wind += self.turbulence.wind(t, np.random.default_rng(turbulence_stream), self.wind)

        nominal = np.array(layout.values, dtype=float)
        if self.mismatch is not None:
            nominal[layout.index("mass")] *= self.mismatch.mass_scale
            for name in _INERTIA_NAMES:
                nominal[layout.index(name)] *= self.mismatch.inertia_scale
            for i in range(n_rotors):
                nominal[layout.index(f"k_thrust[{i}]")] *= self.mismatch.k_thrust_scale
        health = np.ones((n, n_rotors))
        for fault in self.faults:
            health[t >= fault.at, fault.rotor] *= fault.effectiveness
        parameters = np.tile(nominal, (n, 1))
        for i in range(n_rotors):
            for name in (f"k_thrust[{i}]", f"k_torque[{i}]"):
                parameters[:, layout.index(name)] *= health[:, i]

        noise = np.zeros((n, N_BODY_STATES))
        if self.noise is not None:
            noise = (
                np.random.default_rng(noise_stream).standard_normal((n, N_BODY_STATES))
                * self.noise.std
            )
        return DisturbanceSamples(wind, parameters, health, noise)
