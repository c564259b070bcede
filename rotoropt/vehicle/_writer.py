"""Write a :class:`Vehicle` as a vehicle file (docs/vehicle-files.md) that loads back equal.

:func:`vehicle_toml` gives the text, :func:`save_vehicle` writes it (atomically).

Every rotor gets its own ``[[rotors]]`` table with its full propeller and motor, so a
fit that moved one rotor's coefficients needs no table of shared defaults. Angles are
written in degrees, as vehicle files give them; numbers with ``repr`` precision, so that
``load_vehicle`` of the text reproduces ``v`` (angles to rounding of the degree
conversion, 1e-16 relative).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from rotoropt.vehicle._parts import Vehicle

__all__ = ["save_vehicle", "vehicle_toml"]


def _value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    if isinstance(value, int):
        return str(value)
    return repr(float(value))


def _propeller(rotor) -> dict:
    prop = rotor.propeller
    table = {"model": prop.model, "k_thrust": prop.k_thrust, "k_torque": prop.k_torque}
    geometry = prop.geometry
    if geometry is not None:
        table.update(
            diameter=geometry.diameter,
            chord=geometry.chord,
            blades=int(geometry.blades),
            twist=math.degrees(geometry.twist),
            lift_slope=geometry.lift_slope,
            drag_coefficient=geometry.drag_coefficient,
            air_density=geometry.air_density,
            root_cutout=geometry.root_cutout,
            tip_loss=geometry.tip_loss,
        )
        if geometry.pitch is not None:
            table["pitch"] = geometry.pitch
        else:
            table["theta_75"] = math.degrees(geometry.theta_75)
    else:
        if prop.diameter is not None:
            table["diameter"] = prop.diameter
        table["air_density"] = prop.air_density
    return table


def _motor(rotor) -> dict:
    motor = rotor.motor
    table = {
        "k_e": motor.k_e,
        "resistance": motor.resistance,
        "k_df": motor.k_df,
        "rotor_inertia": motor.rotor_inertia,
        "v_max": motor.v_max,
    }
    if motor.k_tau is not None:
        table["k_tau"] = motor.k_tau
    return table


def vehicle_toml(vehicle: Vehicle, *, comment: str = "") -> str:
    """The vehicle-file text of ``vehicle``, which :func:`load_vehicle` reads back equal.

    Parameters
    ----------
    vehicle : Vehicle
    comment : str
        Lines written at the top as ``#`` comments (e.g. where the values came from).

    Returns
    -------
    str
        TOML text (docs/vehicle-files.md), SI units, angles in degrees.
    """
    lines = [f"# {line}".rstrip() for line in comment.splitlines()]
    if lines:
        lines.append("")
    top = {"name": vehicle.name}
    if vehicle.citation:
        top["source"] = vehicle.citation
    if vehicle.description:
        top["description"] = vehicle.description
    inertia = vehicle.inertia_matrix
    diagonal = not np.any(inertia - np.diag(np.diag(inertia)))
    top.update(
        mass=vehicle.mass,
        gravity=vehicle.gravity,
        inertia=list(inertia.diagonal()) if diagonal else [list(row) for row in inertia],
    )
    lines += [f"{key} = {_value(value)}" for key, value in top.items()]
    lines += ["", "[aero]", f"drag = {_value(vehicle.aero.drag)}"]
    lines.append(f"rotor_drag = {_value(vehicle.aero.rotor_drag)}")
    for rotor in vehicle.rotors:
        lines += ["", "[[rotors]]", f"arm = {_value(rotor.arm)}"]
        lines.append(f"angle = {_value(math.degrees(rotor.angle))}")
        lines.append(f'spin = "{"cw" if rotor.spin == 1 else "ccw"}"')
        lines.append(f"height = {_value(rotor.height)}")
        for name, table in (("propeller", _propeller(rotor)), ("motor", _motor(rotor))):
            lines.append(f"[rotors.{name}]")
            lines += [f"{key} = {_value(value)}" for key, value in table.items()]
    return "\n".join(lines) + "\n"


def save_vehicle(vehicle: Vehicle, path: str | Path, *, comment: str = "") -> Path:
    """Write ``vehicle`` as a vehicle file at ``path`` (``.toml``), atomically.

    Parameters
    ----------
    vehicle : Vehicle
    path : str or Path
        Destination; its folder must exist and its suffix be ``.toml``.
    comment : str
        Lines written at the top as ``#`` comments.

    Returns
    -------
    Path
        The file written.
    """
    from rotoropt._util.output import atomic_write_text, output_file

    text = vehicle_toml(vehicle, comment=comment)
    return atomic_write_text(output_file(path, what="vehicle file", suffixes=(".toml",)), text)
