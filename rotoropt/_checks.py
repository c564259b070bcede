"""Input checks shared by the signal modules; each raises ValueError naming the value."""

from __future__ import annotations

import numpy as np


def number(value, name: str, *, minimum: float | None = None, strict: bool = False) -> float:
    """``value`` as a finite float, optionally ``>= minimum`` (``> minimum`` if ``strict``)."""
    result = float(value)
    if not np.isfinite(result):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    if minimum is not None and (result <= minimum if strict else result < minimum):
        raise ValueError(f"{name} must be {'>' if strict else '>='} {minimum}, got {value!r}")
    return result


def vector3(
    value,
    name: str,
    *,
    broadcast: bool = False,
    minimum: float | None = None,
    strict: bool = False,
) -> tuple[float, float, float]:
    """``value`` as 3 finite floats (a single number too, if ``broadcast``)."""
    array = np.asarray(value, dtype=float)
    if broadcast and array.ndim == 0:
        array = np.full(3, float(array))
    if array.shape != (3,) or not np.all(np.isfinite(array)):
        what = "a finite number or 3 finite numbers" if broadcast else "3 finite numbers"
        raise ValueError(f"{name} must be {what}, got {value!r}")
    if minimum is not None and np.any(array <= minimum if strict else array < minimum):
        raise ValueError(f"{name} must be {'>' if strict else '>='} {minimum}, got {value!r}")
    return tuple(float(v) for v in array)


def times(time) -> np.ndarray:
    """``time`` as a 1-D float array of finite seconds (a scalar becomes shape (1,))."""
    t = np.atleast_1d(np.asarray(time, dtype=float))
    if t.ndim != 1 or not np.all(np.isfinite(t)):
        raise ValueError(f"time must be a 1-D array of finite seconds, got shape {t.shape}")
    return t
