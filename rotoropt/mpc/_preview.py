"""The reference over an MPC's prediction horizon, sampled or extrapolated."""

from __future__ import annotations

import numpy as np

from rotoropt.references import (
    REF_ACCELERATION,
    REF_POSITION,
    REF_VELOCITY,
    REF_YAW,
    REF_YAW_RATE,
    REFERENCE_FIELDS,
)

__all__ = ["ReferencePreview"]


class ReferencePreview:
    """Reference rows (REFERENCE_FIELDS order, 11 columns) over a prediction horizon.

    With a reference object (anything with ``sample(time) -> ReferenceSamples``) the
    rows are sampled at ``t + k dt``, in blocks cached on the control grid. Without
    one, the current row is extrapolated with its velocity and acceleration.
    """

    _BLOCK = 512

    def __init__(self, horizon: int, dt: float, reference=None) -> None:
        self.horizon, self.dt, self.reference = horizon, dt, reference
        self._start: int | None = None
        self._rows = np.zeros((0, len(REFERENCE_FIELDS)))

    def rows(self, t: float, row: np.ndarray) -> np.ndarray:
        """The rows at ``t + k dt``, ``k = 0..N`` (N + 1, 11)."""
        n = self.horizon
        if self.reference is None:
            tau = np.arange(n + 1)[:, None] * self.dt
            rows = np.repeat(np.asarray(row, float)[None, : len(REFERENCE_FIELDS)], n + 1, axis=0)
            accel = rows[:, REF_ACCELERATION]
            rows[:, REF_POSITION] += rows[:, REF_VELOCITY] * tau + 0.5 * accel * tau**2
            rows[:, REF_VELOCITY] += accel * tau
            rows[:, REF_YAW] += rows[:, REF_YAW_RATE] * tau[:, 0]
            return rows
        k = int(round(t / self.dt))
        if abs(k * self.dt - t) > 1e-6 * max(1.0, abs(t)):
            return self._sample(t + np.arange(n + 1) * self.dt)
        if self._start is None or k < self._start or k + n >= self._start + len(self._rows):
            self._start = k
            self._rows = self._sample((k + np.arange(self._BLOCK + n + 1)) * self.dt)
        i = k - self._start
        return self._rows[i : i + n + 1]

    def _sample(self, times: np.ndarray) -> np.ndarray:
        return np.asarray(self.reference.sample(times).as_array(), dtype=float)
