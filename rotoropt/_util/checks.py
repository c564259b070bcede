"""Input checks shared by the signal modules; each raises ValueError naming the value."""

from __future__ import annotations

import math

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


def _is_real(value) -> bool:
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(
        value, bool | np.bool_
    )


def positive(value, name: str, *, unit: str = "") -> float:
    """``value`` as a finite float ``> 0``; a bool, a string or NaN is refused by name."""
    if not _is_real(value) or not (math.isfinite(value) and value > 0):
        suffix = f" {unit}" if unit else ""
        raise ValueError(f"{name} = {value!r}: must be a finite number > 0{suffix}")
    return float(value)


def whole(value, name: str, *, minimum: int = 1) -> int:
    """``value`` as an int ``>= minimum`` (a float with a fraction or a bool is refused)."""
    if (
        isinstance(value, bool | np.bool_)
        or not isinstance(value, int | np.integer)
        or value < minimum
    ):
        raise ValueError(f"{name} = {value!r}: must be a whole number >= {minimum}")
    return int(value)


def choice(value, name: str, options) -> str:
    """``value`` if it is one of ``options``, else a ValueError listing them."""
    if value not in options:
        raise ValueError(f"{name} = {value!r}: choose one of {', '.join(map(repr, options))}")
    return value


FULL_TURN = 2 * math.pi


def angle(value, name: str) -> float:
    """An angle in radians within one full turn ``[-2 pi, 2 pi]``.

    Larger magnitudes are refused rather than wrapped: ``yaw=90`` is almost always 90
    degrees passed where radians are expected (``math.radians(90)`` is 1.571).
    """
    if not _is_real(value) or not math.isfinite(value):
        raise ValueError(f"{name} = {value!r}: must be a finite angle in radians")
    if abs(value) > FULL_TURN + 1e-12:
        raise ValueError(
            f"{name} = {value!r} rad is more than a full turn (2 pi = 6.283 rad); angles are "
            f"in radians: for {value!r} degrees pass math.radians({value!r}) = "
            f"{math.radians(value):.4g}"
        )
    return float(value)
