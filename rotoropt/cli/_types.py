"""argparse ``type=`` converters: each option's value is checked when it is parsed.

argparse turns the ``ArgumentTypeError`` raised here into a one-line usage error
("argument --duration: must be a time > 0 s, got -1") with exit status 2, before any
vehicle is loaded or any Function built.
"""

from __future__ import annotations

import argparse
import math

__all__ = ["angle_deg", "at_least", "fraction", "positive", "positive_int", "real"]


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return value


def real(text: str) -> float:
    """Any finite number."""
    return _number(text)


def positive(what: str = "value", *, maximum: float | None = None, unit: str = ""):
    """A converter for a finite number ``> 0`` (and ``<= maximum``)."""
    suffix = f" {unit}" if unit else ""

    def convert(text: str) -> float:
        value = _number(text)
        if value <= 0:
            raise argparse.ArgumentTypeError(f"{what} must be > 0{suffix}, got {text}")
        if maximum is not None and value > maximum:
            raise argparse.ArgumentTypeError(
                f"{what} must be at most {maximum:g}{suffix}, got {text}"
            )
        return value

    convert.__name__ = what  # argparse names the type in "invalid <name> value" messages
    return convert


def at_least(what: str, minimum: float, *, unit: str = ""):
    """A converter for a finite number ``>= minimum``."""
    suffix = f" {unit}" if unit else ""

    def convert(text: str) -> float:
        value = _number(text)
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{what} must be >= {minimum:g}{suffix}, got {text}")
        return value

    convert.__name__ = what
    return convert


def positive_int(what: str = "count", *, note: str = ""):
    """A converter for a whole number ``>= 1`` (``note`` is appended to the refusal)."""

    def convert(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            message = f"{what} must be a whole number, got {text!r}"
            raise argparse.ArgumentTypeError(message) from None
        if value < 1:
            raise argparse.ArgumentTypeError(f"{what} must be >= 1{note}, got {text}")
        return value

    convert.__name__ = what
    return convert


def fraction(what: str = "fraction"):
    """A converter for a number in ``[0, 1]``."""

    def convert(text: str) -> float:
        value = _number(text)
        if not 0 <= value <= 1:
            raise argparse.ArgumentTypeError(f"{what} must be in [0, 1], got {text}")
        return value

    convert.__name__ = what
    return convert


def angle_deg(text: str) -> float:
    """An angle in degrees within one full turn, ``[-360, 360]``."""
    value = _number(text)
    if abs(value) > 360:
        raise argparse.ArgumentTypeError(
            f"angle must be in degrees within [-360, 360], got {text} (is it in radians?)"
        )
    return value
