"""Fitted entries of the parameter vector back into a :class:`Vehicle` (fields by name)."""

from __future__ import annotations

import dataclasses
import re

import numpy as np

from rotoropt.vehicle._parts import Vehicle

__all__ = ["check_fittable", "vehicle_with"]

_INERTIA = {"I_xx": (0, 0), "I_yy": (1, 1), "I_zz": (2, 2), "I_xy": (0, 1), "I_xz": (0, 2)}
_INERTIA["I_yz"] = (1, 2)
_PROPELLER = ("k_thrust", "k_torque")
_MOTOR = ("k_e", "resistance", "k_df", "rotor_inertia")


def check_fittable(vehicle: Vehicle, entries) -> None:
    """Refuse a fit of blade-element coefficients (they follow from the blade geometry)."""
    for entry in entries:
        match = re.fullmatch(r"(k_thrust|k_torque)\[(\d+)\]", entry)
        if match and vehicle.rotors[int(match.group(2))].propeller.model == "bemt":
            raise ValueError(
                f"fit: {entry}: rotor {match.group(2)} of {vehicle.name} uses a blade-element "
                "propeller, whose coefficients follow from its blade geometry; fit a "
                "quadratic-propeller vehicle file instead"
            )


def vehicle_with(vehicle: Vehicle, values: dict[str, float]) -> Vehicle:
    """``vehicle`` with the parameter-vector entries ``values`` (name -> SI value) replaced.

    Raises :class:`~rotoropt.VehicleError` when the values make no valid vehicle (an
    inertia that violates the triangle inequality, say).
    """
    inertia = vehicle.inertia_matrix
    mass = vehicle.mass
    drag = list(vehicle.aero.drag)
    rotor_drag = vehicle.aero.rotor_drag
    rotors = [dict(propeller={}, motor={}) for _ in vehicle.rotors]
    for name, value in values.items():
        value = float(value)
        match = re.fullmatch(r"(\w+)\[(\d+)\]", name)
        if name == "mass":
            mass = value
        elif name in _INERTIA:
            row, col = _INERTIA[name]
            inertia[row, col] = inertia[col, row] = value
        elif name.startswith("drag_"):
            drag["xyz".index(name[-1])] = value
        elif name == "rotor_drag":
            rotor_drag = value
        elif match and match.group(1) in _PROPELLER:
            rotors[int(match.group(2))]["propeller"][match.group(1)] = value
        elif match and match.group(1) in _MOTOR:
            rotors[int(match.group(2))]["motor"][match.group(1)] = value
        elif match and match.group(1) == "k_tau":
            continue  # an ideal BLDC's torque constant is its k_e: nothing to store
        else:
            raise KeyError(f"no vehicle field for the parameter {name!r}")
    new_rotors = tuple(
        dataclasses.replace(
            rotor,
            propeller=dataclasses.replace(rotor.propeller, **change["propeller"]),
            motor=dataclasses.replace(rotor.motor, **change["motor"]),
        )
        for rotor, change in zip(vehicle.rotors, rotors, strict=True)
    )
    return vehicle.replace(
        mass=mass,
        inertia=tuple(tuple(float(v) for v in row) for row in np.asarray(inertia)),
        rotors=new_rotors,
        aero=dataclasses.replace(vehicle.aero, drag=tuple(drag), rotor_drag=rotor_drag),
    )
