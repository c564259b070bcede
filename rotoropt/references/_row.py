"""The layout of a reference row: the 11 columns every reference samples and every
controller reads, by name (NED, SI units, radians)."""

from __future__ import annotations

__all__ = [
    "REFERENCE_FIELDS",
    "REF_ACCELERATION",
    "REF_POSITION",
    "REF_VELOCITY",
    "REF_YAW",
    "REF_YAW_RATE",
]

REFERENCE_FIELDS = ("x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az", "yaw", "yaw_rate")
"""Column names of :meth:`ReferenceSamples.as_array` (NED, SI units)."""
# The columns of a reference row by name, so that code says row[REF_YAW], not row[9].
REF_POSITION = slice(0, 3)
"""Position (m, NED)."""
REF_VELOCITY = slice(3, 6)
"""Velocity (m/s, NED)."""
REF_ACCELERATION = slice(6, 9)
"""Acceleration (m/s^2, NED)."""
REF_YAW = 9
"""Yaw (rad)."""
REF_YAW_RATE = 10
"""Yaw rate (rad/s)."""
