"""Plausibility of a vehicle: values that are possible but outside what multicopters have.

Impossible values (a negative mass, a non-definite inertia, ...) are errors raised by
:func:`rotoropt.vehicle._parts.check_vehicle`. The values here are merely implausible: a typo
(1000 for 0.1), the wrong unit (mm for m, rpm for rad/s), or a model that was never
meant to fly. :func:`vehicle_warnings` names each one with its value and the range it
left; ``load_vehicle`` emits them as :class:`~rotoropt.errors.ImplausibleVehicleWarning` and
``rotoropt show`` prints them. The ranges and their sources are in
``docs/vehicle-files.md`` ("Plausible ranges"). The allocation conditioning reuses the
allocation matrix of :mod:`rotoropt.physics._rotor_geometry` (the model's own expressions).
"""

from __future__ import annotations

import math

import numpy as np

from rotoropt.vehicle._parts import static_allocation

__all__ = ["RANGES", "allocation_condition", "vehicle_warnings"]

#: (low, high, unit, what): the plausible range of each checked quantity.
RANGES: dict[str, tuple[float, float, str, str]] = {
    "mass": (0.005, 1000.0, "kg", "total mass"),
    "arm": (0.01, 5.0, "m", "arm length"),
    "inertia_ratio": (0.01, 2.25, "", "principal moment / (mass * longest arm^2)"),
    "rotor_inertia_share": (0.0, 1.0, "", "n * rotor_inertia / largest principal moment"),
    "v_max": (1.0, 120.0, "V", "supply voltage"),
    "kv": (50.0, 60000.0, "rpm/V", "motor velocity constant 60 / (2 pi k_e)"),
    "resistance": (0.005, 20.0, "ohm", "winding resistance"),
    "allocation_condition": (1.0, 10.0, "", "condition number of the row-scaled allocation"),
}


def _outside(key: str, value: float, where: str) -> str | None:
    low, high, unit, what = RANGES[key]
    if low <= value <= high:
        return None
    suffix = f" {unit}" if unit else ""
    return (
        f"{where}: {what} {value:.4g}{suffix} is outside the plausible range "
        f"[{low:g}, {high:g}]{suffix} (docs/vehicle-files.md, 'Plausible ranges')"
    )


def allocation_condition(vehicle) -> float:
    """Condition number of the allocation matrix with each row scaled to unit length.

    1 for the symmetric presets (their scaled rows are orthogonal). A large value means
    one wrench direction gets only ``1/condition`` of the authority of the best one, so
    hover or yaw can need far more than the motors give for a small moment.
    """
    matrix = static_allocation(vehicle)
    return float(np.linalg.cond(matrix / np.linalg.norm(matrix, axis=1)[:, None]))


def vehicle_warnings(vehicle) -> tuple[str, ...]:
    """One message per implausible value of ``vehicle`` (empty for the presets)."""
    found = [_outside("mass", vehicle.mass, "mass")]
    arms = [rotor.arm for rotor in vehicle.rotors]
    found += [_outside("arm", arm, f"rotors[{i}].arm") for i, arm in enumerate(arms)]
    moments = np.linalg.eigvalsh(np.asarray(vehicle.inertia, dtype=float))
    scale = vehicle.mass * max(arms) ** 2
    for moment in (moments[0], moments[-1]):
        found.append(_outside("inertia_ratio", moment / scale, "inertia"))
    motor_values = {
        "v_max": lambda m: m.v_max,
        "kv": lambda m: 60.0 / (2 * math.pi * m.k_e),
        "resistance": lambda m: m.resistance,
    }
    for key, value_of in motor_values.items():
        # One message per quantity: the first rotor outside, and how many others are.
        bad = [
            (i, message)
            for i, rotor in enumerate(vehicle.rotors)
            if (message := _outside(key, value_of(rotor.motor), f"rotors[{i}].motor"))
        ]
        if bad:
            more = f" (and {len(bad) - 1} more rotors)" if len(bad) > 1 else ""
            found.append(bad[0][1] + more)
    share = vehicle.n_rotors * max(r.motor.rotor_inertia for r in vehicle.rotors) / moments[-1]
    found.append(_outside("rotor_inertia_share", share, "rotor_inertia"))
    found.append(_outside("allocation_condition", allocation_condition(vehicle), "rotors"))
    unique = dict.fromkeys(message for message in found if message is not None)
    return tuple(unique)
