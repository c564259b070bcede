"""Scalar figures of merit of a flight: tracking error, step response, energy, saturation."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import trapezoid

__all__ = ["FlightMetrics", "flight_metrics"]


@dataclass(frozen=True)
class FlightMetrics:
    """Figures of merit of one flight (see :func:`flight_metrics` for the definitions)."""

    rmse: float
    """m: root mean square of the 3-D position error over the samples."""
    max_error: float
    """m: largest 3-D position error."""
    settling_time: float | None
    """s (on the time axis of the flight): when the position enters the band for good."""
    overshoot: float | None
    """Fraction of the step length (>= 0) the position goes past the target."""
    energy: float
    """J: electrical energy, the time integral of the power."""
    peak_current: float
    """A: largest magnitude of any motor current."""
    saturated_fraction: float
    """In [0, 1]: fraction of the samples with any actuator saturated."""

    def to_dict(self) -> dict:
        """The metrics as a plain dict (JSON-ready; ``None`` where not defined)."""
        keys = ("rmse", "max_error", "settling_time", "overshoot", "energy")
        keys += ("saturated_fraction", "peak_current")
        return {key: getattr(self, key) for key in keys}


def _array(value, name: str, shape_hint: str) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite ({shape_hint})")
    return array


def flight_metrics(
    time,
    position,
    reference_position,
    *,
    power,
    current,
    saturated,
    step_from=None,
    step_to=None,
    band: float = 0.02,
) -> FlightMetrics:
    """Figures of merit of a flight sampled at N times.

    Parameters
    ----------
    time : (N,) array_like, s, increasing
    position, reference_position : (N, 3) array_like, NED m
    power : (N,) array_like, W
        Total electrical power.
    current : (N,) or (N, n) array_like, A
        Motor currents.
    saturated : (N,) or (N, n) array_like of bool
        Whether an actuator (any, for 2-D input) is at a limit at each sample.
    step_from, step_to : (3,) array_like, NED m, optional
        Start and target of a step reference; needed for ``settling_time`` and
        ``overshoot`` (both ``None`` without them or for a zero-length step).
    band : float, in (0, 1)
        Settling band as a fraction of the step length (0.02 = 2 %).

    Returns
    -------
    FlightMetrics
        ``rmse = sqrt(mean |p - p_ref|^2)``, ``max_error = max |p - p_ref|``;
        ``settling_time``: the time after which ``|p - step_to|`` stays within
        ``band |step_to - step_from|``, linearly interpolated between the last sample
        outside and the first inside the band (``time[0]`` if always inside, ``None``
        if the last sample is outside); ``overshoot = max(0, max_t (p - step_to) . e)
        / |step|`` with ``e`` the unit step direction; ``energy`` by the trapezoidal
        rule; ``peak_current = max |current|``; ``saturated_fraction`` the share of
        samples with any saturation.
    """
    t, p, ref, pw, cur, sat = _check_samples(
        time, position, reference_position, power, current, saturated
    )
    band = float(band)
    if not 0.0 < band < 1.0:
        raise ValueError(f"band must be in (0, 1), got {band!r}")
    error = np.linalg.norm(p - ref, axis=1)
    if (step_from is None) != (step_to is None):
        raise ValueError("give both step_from and step_to, or neither")
    settling, overshoot = None, None
    if step_to is not None:
        settling, overshoot = _step_response(t, p, step_from, step_to, band)
    peak_current = float(np.max(np.abs(cur))) if cur.size else 0.0
    saturated_any = sat if sat.ndim == 1 else np.any(sat, axis=1)
    return FlightMetrics(
        rmse=float(np.sqrt(np.mean(error**2))),
        max_error=float(np.max(error)),
        settling_time=settling,
        overshoot=overshoot,
        energy=float(trapezoid(pw, t)) if len(t) > 1 else 0.0,
        peak_current=peak_current,
        saturated_fraction=float(np.mean(saturated_any)),
    )


def _check_samples(time, position, reference_position, power, current, saturated):
    """The sampled signals as arrays, each checked for finiteness and shape."""
    t = _array(time, "time", "(N,) s")
    n = len(t)
    if t.ndim != 1 or n < 1:
        raise ValueError(f"time must have shape (N,) with N >= 1, got shape {t.shape}")
    if np.any(np.diff(t) <= 0):
        raise ValueError("time must be strictly increasing")
    p = _array(position, "position", "(N, 3) m")
    ref = _array(reference_position, "reference_position", "(N, 3) m")
    for name, array in (("position", p), ("reference_position", ref)):
        if array.shape != (n, 3):
            raise ValueError(f"{name} must have shape ({n}, 3), got shape {array.shape}")
    pw = _array(power, "power", "(N,) W")
    if pw.shape != (n,):
        raise ValueError(f"power must have shape ({n},), got shape {pw.shape}")
    cur = _array(current, "current", "(N,) or (N, n) A")
    if cur.shape[:1] != (n,) or cur.ndim > 2:
        raise ValueError(f"current must have shape ({n},) or ({n}, n), got shape {cur.shape}")
    sat = np.asarray(saturated, dtype=bool)
    if sat.shape[:1] != (n,) or sat.ndim > 2:
        raise ValueError(f"saturated must have shape ({n},) or ({n}, n), got shape {sat.shape}")
    return t, p, ref, pw, cur, sat


def _step_response(t, p, step_from, step_to, band: float):
    """Settling time and overshoot of the step ``step_from -> step_to`` (both ``None``
    for a zero-length step)."""
    start = _array(step_from, "step_from", "(3,) m")
    target = _array(step_to, "step_to", "(3,) m")
    if start.shape != (3,) or target.shape != (3,):
        raise ValueError(
            f"step_from and step_to must have shape (3,), got {start.shape}, {target.shape}"
        )
    length = float(np.linalg.norm(target - start))
    if length == 0.0:
        return None, None
    settling = _settling_time(t, np.linalg.norm(p - target, axis=1), band * length)
    direction = (target - start) / length
    overshoot = max(0.0, float(np.max((p - target) @ direction)) / length)
    return settling, overshoot


def _settling_time(t: np.ndarray, distance: np.ndarray, limit: float) -> float | None:
    outside = np.flatnonzero(distance > limit)
    if len(outside) == 0:
        return float(t[0])
    last = outside[-1]
    if last == len(t) - 1:
        return None
    # Linear interpolation of the crossing between the last sample outside and the next.
    d0, d1 = distance[last], distance[last + 1]
    fraction = (d0 - limit) / (d0 - d1)
    return float(t[last] + fraction * (t[last + 1] - t[last]))
