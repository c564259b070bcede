"""Vehicle description files (TOML) and the presets shipped with rotoropt.

The file format is documented in ``docs/vehicle-files.md``. Every problem is
reported as a :class:`~rotoropt.errors.VehicleError` naming the file, the key and the
value, with a "did you mean" for misspelt keys.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

from rotoropt.errors import VehicleError
from rotoropt.physics._inflow import DEFAULT_AIR_DENSITY
from rotoropt.vehicle._parts import Aero, BladeGeometry, Motor, Propeller, Rotor, Vehicle

__all__ = ["load_vehicle", "preset_names", "vehicle_from_dict"]

_TOP = {
    "name",
    "mass",
    "inertia",
    "gravity",
    "propeller",
    "motor",
    "rotors",
    "aero",
    "source",
    "description",
}
_PROPELLER = {
    "k_thrust",
    "k_torque",
    "model",
    "diameter",
    "chord",
    "blades",
    "pitch",
    "theta_75",
    "twist",
    "lift_slope",
    "drag_coefficient",
    "air_density",
    "root_cutout",
    "tip_loss",
}
_MOTOR = {"k_e", "k_tau", "resistance", "k_df", "rotor_inertia", "v_max"}
_ROTOR = {"arm", "angle", "spin", "height", "propeller", "motor"}
_AERO = {"drag", "rotor_drag"}
# `diameter` and `air_density` alone serve the momentum-theory torque of a quadratic
# propeller; any other of these keys means blade geometry.
_GEOMETRY = _PROPELLER - {"k_thrust", "k_torque", "model", "diameter", "air_density"}


def preset_names() -> list[str]:
    """Names of the presets shipped with rotoropt, sorted."""
    folder = resources.files("rotoropt.vehicle") / "presets"
    return sorted(
        p.name.removesuffix(".toml") for p in folder.iterdir() if p.name.endswith(".toml")
    )


def load_vehicle(name_or_path: str | Path) -> Vehicle:
    """Load a vehicle from a preset name or a TOML file.

    Parameters
    ----------
    name_or_path : str or Path
        A preset name (see :func:`preset_names`) or the path of a vehicle file.

    Returns
    -------
    Vehicle

    Raises
    ------
    VehicleError
        If the name is neither a preset nor a file, or the file is invalid.

    Warns
    -----
    ImplausibleVehicleWarning
        For each value outside what multicopters have (docs/vehicle-files.md,
        "Plausible ranges"): the vehicle loads, but the value is likely a typo.
    """
    text = str(name_or_path)
    path = Path(text)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise VehicleError(f"{text}: no such vehicle file")
        source = str(path)
        raw = path.read_text(encoding="utf-8")
    else:
        names = preset_names()
        if text not in names:
            close = difflib.get_close_matches(text, names, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise VehicleError(
                f"{text!r} is neither a vehicle file nor a preset{hint} presets: {names}"
            )
        source = f"preset:{text}"
        raw = (resources.files("rotoropt.vehicle") / "presets" / f"{text}.toml").read_text("utf-8")
    try:
        data = tomllib.loads(raw)
    except tomllib.TOMLDecodeError as error:
        raise VehicleError(f"{source}: not valid TOML: {error}") from None
    vehicle = vehicle_from_dict(data, source=source)
    _warn_implausible(vehicle)
    return vehicle


def _warn_implausible(vehicle: Vehicle) -> None:
    """Warn once per implausible value (see :mod:`rotoropt.vehicle._plausibility`)."""
    import warnings

    from rotoropt.errors import ImplausibleVehicleWarning
    from rotoropt.vehicle._plausibility import vehicle_warnings

    for message in vehicle_warnings(vehicle):
        warnings.warn(f"{vehicle.source}: {message}", ImplausibleVehicleWarning, stacklevel=3)


class _Reader:
    """Typed access to one table of a vehicle file, with messages that name the key."""

    def __init__(self, source: str, where: str, table: Any, allowed: set[str]) -> None:
        self.source, self.where = source, where
        if not isinstance(table, dict):
            raise self.error("", table, "must be a table")
        self.table = table
        for key in table:
            if key not in allowed:
                close = difflib.get_close_matches(key, sorted(allowed), n=1)
                hint = f"; did you mean {close[0]!r}?" if close else ""
                raise self.error(key, table[key], f"unknown key{hint}")

    def key(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def error(self, key: str, value: Any, problem: str) -> VehicleError:
        name = self.key(key) if key else self.where
        return VehicleError(f"{self.source}: {name} = {value!r}: {problem}")

    def number(self, key: str, default: float | None = None, *, required: bool = True) -> Any:
        if key not in self.table:
            if default is None and required:
                raise VehicleError(f"{self.source}: missing key {self.key(key)!r}")
            return default
        value = self.table[key]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(key, value, "must be a number")
        return float(value)

    def boolean(self, key: str, default: bool) -> bool:
        value = self.table.get(key, default)
        if not isinstance(value, bool):
            raise self.error(key, value, "must be true or false")
        return value

    def vector(self, key: str, length: int, default: tuple | None = None) -> Any:
        if key not in self.table:
            if default is None:
                raise VehicleError(f"{self.source}: missing key {self.key(key)!r}")
            return default
        value = self.table[key]
        if not (
            isinstance(value, list)
            and len(value) == length
            and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
        ):
            raise self.error(key, value, f"must be a list of {length} numbers")
        return tuple(float(v) for v in value)


def _inertia(reader: _Reader) -> tuple[tuple[float, float, float], ...]:
    value = reader.table.get("inertia")
    if value is None:
        raise VehicleError(f"{reader.source}: missing key 'inertia'")
    numeric = (int, float)
    if (
        isinstance(value, list)
        and len(value) == 3
        and all(isinstance(v, numeric) and not isinstance(v, bool) for v in value)
    ):
        ixx, iyy, izz = (float(v) for v in value)
        return ((ixx, 0.0, 0.0), (0.0, iyy, 0.0), (0.0, 0.0, izz))
    if (
        isinstance(value, list)
        and len(value) == 3
        and all(
            isinstance(row, list)
            and len(row) == 3
            and all(isinstance(v, numeric) and not isinstance(v, bool) for v in row)
            for row in value
        )
    ):
        return tuple(tuple(float(v) for v in row) for row in value)
    raise reader.error("inertia", value, "must be [Ixx, Iyy, Izz] or a 3 x 3 nested list")


def _propeller(source: str, where: str, table: dict) -> Propeller:
    reader = _Reader(source, where, table, _PROPELLER)
    model = table.get("model", "quadratic")
    if model not in ("quadratic", "bemt"):
        raise reader.error("model", model, 'must be "quadratic" or "bemt"')
    geometry = None
    if any(key in table for key in _GEOMETRY):
        blades = table.get("blades")
        if blades is None:
            raise VehicleError(
                f"{source}: missing key {reader.key('blades')!r} (blade geometry is given)"
            )
        if isinstance(blades, bool) or not isinstance(blades, int):
            raise reader.error("blades", blades, "must be a whole number")
        theta_75 = reader.number("theta_75", required=False)
        geometry = BladeGeometry(
            diameter=reader.number("diameter"),
            chord=reader.number("chord"),
            blades=blades,
            pitch=reader.number("pitch", required=False),
            theta_75=None if theta_75 is None else math.radians(theta_75),
            twist=math.radians(reader.number("twist", 0.0)),
            lift_slope=reader.number("lift_slope", 5.7),
            drag_coefficient=reader.number("drag_coefficient", 0.01),
            air_density=reader.number("air_density", DEFAULT_AIR_DENSITY),
            root_cutout=reader.number("root_cutout", 0.15),
            tip_loss=reader.boolean("tip_loss", False),
        )
    return Propeller(
        k_thrust=reader.number("k_thrust"),
        k_torque=reader.number("k_torque"),
        model=model,
        geometry=geometry,
        diameter=reader.number("diameter", required=False),
        air_density=reader.number("air_density", DEFAULT_AIR_DENSITY),
    )


def _motor(source: str, where: str, table: dict) -> Motor:
    reader = _Reader(source, where, table, _MOTOR)
    return Motor(
        k_e=reader.number("k_e"),
        resistance=reader.number("resistance"),
        rotor_inertia=reader.number("rotor_inertia"),
        v_max=reader.number("v_max"),
        k_df=reader.number("k_df", 0.0),
        k_tau=reader.number("k_tau", required=False),
    )


def _rotor(source: str, i: int, table: Any, propeller: dict, motor: dict) -> Rotor:
    where = f"rotors[{i}]"
    reader = _Reader(source, where, table, _ROTOR)
    spin = table.get("spin")
    if spin is None:
        raise VehicleError(f"{source}: missing key {reader.key('spin')!r}")
    if spin not in ("cw", "ccw"):
        raise reader.error("spin", spin, 'must be "cw" or "ccw" (seen from above)')
    prop_override = _Reader(
        source, f"{where}.propeller", table.get("propeller", {}), _PROPELLER
    ).table
    motor_override = _Reader(source, f"{where}.motor", table.get("motor", {}), _MOTOR).table
    return Rotor(
        arm=reader.number("arm"),
        angle=math.radians(reader.number("angle")),
        spin=1 if spin == "cw" else -1,
        height=reader.number("height", 0.0),
        propeller=_propeller(source, f"{where}.propeller", {**propeller, **prop_override}),
        motor=_motor(source, f"{where}.motor", {**motor, **motor_override}),
    )


def vehicle_from_dict(data: dict, *, source: str = "<dict>") -> Vehicle:
    """Build a :class:`Vehicle` from a parsed vehicle file (a dict as ``tomllib`` returns).

    Raises
    ------
    VehicleError
        Naming ``source``, the key and the value of the first problem found.
    """
    top = _Reader(source, "", data, _TOP)
    name = data.get("name")
    if not isinstance(name, str) or not name:
        raise VehicleError(
            f"{source}: missing key 'name'"
            if name is None
            else f"{source}: name = {name!r}: must be a non-empty string"
        )
    propeller = _Reader(source, "propeller", data.get("propeller", {}), _PROPELLER).table
    motor = _Reader(source, "motor", data.get("motor", {}), _MOTOR).table
    rotors = data.get("rotors")
    if rotors is None:
        raise VehicleError(f"{source}: missing key 'rotors' (one [[rotors]] table per rotor)")
    if not isinstance(rotors, list):
        raise top.error("rotors", rotors, "must be an array of tables [[rotors]]")
    aero = _Reader(source, "aero", data.get("aero", {}), _AERO)
    for key in ("source", "description"):
        if key in data and not isinstance(data[key], str):
            raise top.error(key, data[key], "must be a string")
    return Vehicle(
        name=name,
        mass=top.number("mass"),
        inertia=_inertia(top),
        gravity=top.number("gravity", 9.81),
        rotors=tuple(_rotor(source, i, r, propeller, motor) for i, r in enumerate(rotors)),
        aero=Aero(
            drag=aero.vector("drag", 3, (0.0, 0.0, 0.0)), rotor_drag=aero.number("rotor_drag", 0.0)
        ),
        source=source,
        citation=data.get("source", ""),
        description=data.get("description", ""),
    )
