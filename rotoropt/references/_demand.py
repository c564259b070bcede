"""What a reference asks of a vehicle: tilt and thrust along the path, and a time scaling
that brings it within the vehicle's limits.

A multicopter's thrust is its only force that it steers (along ``-b3``), so following a
reference acceleration ``a`` (NED) takes the specific thrust ``g e3 - a``: a combined
tilt ``acos((g - a_z) / |g e3 - a|)`` and a total thrust ``m |g e3 - a|`` (differential
flatness, e.g. Mellinger & Kumar, ICRA 2011). Drag is neglected here: it adds a force
along the reference velocity, so on fast references the true demand differs (it is not
a bound). The figure-eight of the comparison study asks for more sideways acceleration
than 35 deg allows; every controller then cuts its corners, so :func:`reference_demand`
says so before the flight.

Slowing a reference down by a factor ``k`` (``t -> t / k``) divides its velocities by
``k`` and its accelerations by ``k^2``: :func:`feasible_time_scale` finds the smallest
``k >= 1`` that keeps the demand within the limits, and :class:`TimeScaled` flies it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rotoropt.references._curves import ReferenceSamples, Step

__all__ = ["ReferenceDemand", "TimeScaled", "feasible_time_scale", "reference_demand"]

TILT_LIMIT = math.radians(35.0)
"""Default tilt limit (rad): the PID's and the MPCs' default."""
THRUST_LIMIT = 0.9
"""Default share of full thrust the path may take (the rest is attitude authority)."""
_SAMPLE_STEP = 0.01
"""s between the samples a demand is taken at: 100 per second resolve every preset
reference's acceleration peaks (their fastest period is 2 s)."""


@dataclass(frozen=True)
class ReferenceDemand:
    """The largest tilt and thrust a reference asks for (drag neglected)."""

    max_tilt: float
    """Largest combined tilt ``acos(cos(phi) cos(theta))`` asked for (rad)."""
    max_tilt_time: float
    """When it is asked for (s)."""
    max_thrust_fraction: float
    """Largest total thrust asked for, as a fraction of all rotors at ``omega_max``."""
    tilt_limit: float
    """The limit it is checked against (rad)."""
    thrust_limit: float
    """The thrust fraction it is checked against (the rest is left for attitude control)."""
    jump_time: float | None = None
    """When the reference first jumps (a step: its position moves by more than its
    velocity accounts for), ``None`` for a continuous one. A jump asks for no
    acceleration in the samples; what it takes is decided by the controller."""

    @property
    def feasible(self) -> bool:
        """Within both limits."""
        return self.max_tilt <= self.tilt_limit and self.max_thrust_fraction <= self.thrust_limit

    def summary(self) -> str:
        """One line for a person: the demand against the limits."""
        verdict = "within the limits" if self.feasible else "NOT feasible"
        if self.jump_time is not None:
            verdict += (
                f"; the reference jumps at t = {self.jump_time:.2f} s (a step), which the "
                "controller's own limits shape"
            )
        return (
            f"reference asks up to {math.degrees(self.max_tilt):.1f} deg of tilt at t = "
            f"{self.max_tilt_time:.2f} s (limit {math.degrees(self.tilt_limit):.0f} deg) and "
            f"{100 * self.max_thrust_fraction:.0f} % of full thrust (limit "
            f"{100 * self.thrust_limit:.0f} %): {verdict} (drag neglected)"
        )


def _check(model, duration: float, tilt_limit: float, thrust_limit: float) -> None:
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration = {duration!r} s: must be finite and > 0")
    if not (math.isfinite(tilt_limit) and 0 < tilt_limit < math.pi / 2):
        raise ValueError(f"tilt_limit = {tilt_limit!r} rad: must be in (0, pi/2)")
    if not (math.isfinite(thrust_limit) and 0 < thrust_limit <= 1):
        raise ValueError(f"thrust_limit = {thrust_limit!r}: must be a fraction in (0, 1]")


def _demand(model, samples: ReferenceSamples):
    """Combined tilt (rad) and thrust fraction per sample."""
    vehicle = model.vehicle
    specific = -np.asarray(samples.acceleration, dtype=float)
    specific[:, 2] += vehicle.gravity
    norm = np.linalg.norm(specific, axis=1)
    tilt = np.arccos(np.clip(specific[:, 2] / np.maximum(norm, 1e-12), -1.0, 1.0))
    full = float(np.sum(model.k_thrust * model.omega_max**2))
    return tilt, vehicle.mass * norm / full


def reference_demand(
    model,
    reference,
    duration: float,
    *,
    tilt_limit: float = TILT_LIMIT,
    thrust_limit: float = THRUST_LIMIT,
) -> ReferenceDemand:
    """The demand of ``reference`` on ``model`` over ``[0, duration]`` s.

    Parameters
    ----------
    model : Model
    reference : Reference
        Anything with ``sample(time) -> ReferenceSamples``.
    duration : float, s
    tilt_limit : float, rad
        The controllers' tilt limit [35 deg, the PID's and the MPCs' default].
    thrust_limit : float
        Fraction of full thrust the path may take [0.9; the rest is attitude authority].
    """
    _check(model, duration, tilt_limit, thrust_limit)
    times = np.linspace(0.0, duration, max(2, int(math.ceil(duration / _SAMPLE_STEP)) + 1))
    samples = reference.sample(times)
    tilt, thrust = _demand(model, samples)
    k = int(np.argmax(tilt))
    # A jump: the position moves between samples by 1 mm more than the larger of the two
    # velocities can carry it (a corner of waypoints only changes the velocity).
    speed = np.linalg.norm(np.asarray(samples.velocity), axis=1)
    moved = np.linalg.norm(np.diff(np.asarray(samples.position), axis=0), axis=1)
    jumps = np.flatnonzero(moved > np.maximum(speed[1:], speed[:-1]) * np.diff(times) + 1e-3)
    jump_time = float(times[jumps[0] + 1]) if len(jumps) else None
    if isinstance(reference, Step) and reference.step_from != reference.step_to:
        jump_time = float(reference.at)  # at t = 0 no pair of samples straddles it
    return ReferenceDemand(
        max_tilt=float(tilt[k]),
        max_tilt_time=float(times[k]),
        max_thrust_fraction=float(np.max(thrust)),
        tilt_limit=tilt_limit,
        thrust_limit=thrust_limit,
        jump_time=jump_time,
    )


@dataclass(frozen=True)
class TimeScaled:
    """``reference`` flown ``factor`` times slower: sampled at ``t / factor``."""

    reference: object
    factor: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.factor) and self.factor > 0):
            raise ValueError(f"time-scale factor = {self.factor!r}: must be finite and > 0")

    def sample(self, time) -> ReferenceSamples:
        k = self.factor
        inner = self.reference.sample(np.asarray(time, dtype=float) / k)
        return ReferenceSamples(
            time=np.asarray(time, dtype=float),
            position=inner.position,
            velocity=inner.velocity / k,
            acceleration=inner.acceleration / k**2,
            yaw=inner.yaw,
            yaw_rate=inner.yaw_rate / k,
        )


def feasible_time_scale(
    model,
    reference,
    duration: float,
    *,
    tilt_limit: float = TILT_LIMIT,
    thrust_limit: float = THRUST_LIMIT,
    tolerance: float = 1e-3,
) -> float:
    """The smallest factor ``k >= 1`` (to ``tolerance``) whose :class:`TimeScaled`
    reference is within the limits over the same part of the path as ``duration`` s of
    the original (the scaled flight lasts ``k duration``).

    Raises
    ------
    ValueError
        When even a standstill (``k`` of 1e6) asks too much: a hover beyond the thrust
        limit.
    """
    _check(model, duration, tilt_limit, thrust_limit)

    def ok(k: float) -> bool:
        scaled = TimeScaled(reference, k)
        return reference_demand(
            model, scaled, k * duration, tilt_limit=tilt_limit, thrust_limit=thrust_limit
        ).feasible

    if ok(1.0):
        return 1.0
    low, high = 1.0, 2.0
    while not ok(high):
        low, high = high, 2.0 * high
        if high > 1e6:
            raise ValueError(f"no time scaling makes this reference feasible for {model!r}")
    # The demand falls monotonically with k (accelerations scale as 1/k^2): bisection.
    while high - low > tolerance * low:
        middle = 0.5 * (low + high)
        low, high = (low, middle) if ok(middle) else (middle, high)
    return high
