"""The blade-element geometry of a propeller: the parameters of :func:`bemt_rotor`.

Plain data in SI units and radians. It is defined here, next to the physics that uses it,
and is a part of a :class:`~rotoropt.vehicle.Vehicle` (``rotoropt.vehicle.BladeGeometry``),
which checks its values.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["BladeGeometry"]


@dataclass(frozen=True)
class BladeGeometry:
    """Blade-element geometry of a propeller (used when ``Propeller.model == "bemt"``)."""

    diameter: float
    """Rotor diameter (m)."""
    chord: float
    """Blade chord, constant along the span (m)."""
    blades: int
    """Number of blades."""
    pitch: float | None = None
    """Geometric pitch per revolution (m); the blade angle is ``atan(pitch / (2 pi r))``."""
    theta_75: float | None = None
    """Blade angle at 75 % radius (rad), used with ``twist`` when ``pitch`` is not given."""
    twist: float = 0.0
    """Linear twist, tip angle minus root angle (rad)."""
    lift_slope: float = 5.7
    """Section lift-curve slope (1/rad)."""
    drag_coefficient: float = 0.01
    """Section profile drag coefficient (-)."""
    air_density: float = 1.225
    """Air density (kg/m^3)."""
    root_cutout: float = 0.15
    """Inner radius without blade, as a fraction of the tip radius (-)."""
    tip_loss: bool = False
    """Prandtl's tip-loss factor on the momentum balance (``docs/model.md``, section 5)."""
