"""Layer 2: what a vehicle is: its parts, vehicle files (TOML) and the shipped presets.

:class:`Vehicle` (with :class:`Rotor`, :class:`Propeller`, :class:`Motor`,
:class:`BladeGeometry` and :class:`Aero`), :func:`load_vehicle`, :func:`vehicle_from_dict`,
:func:`preset_names`, :func:`vehicle_warnings` (values that are possible but implausible),
:func:`vehicle_toml` and :func:`save_vehicle` (a Vehicle written as a vehicle file).
Plain numbers in SI units; the physics is in :mod:`rotoropt.physics`, the model built from a
vehicle in :mod:`rotoropt.model`.
"""

from ._file import load_vehicle as load_vehicle
from ._file import preset_names as preset_names
from ._file import vehicle_from_dict as vehicle_from_dict
from ._parts import Aero as Aero
from ._parts import BladeGeometry as BladeGeometry
from ._parts import Motor as Motor
from ._parts import Propeller as Propeller
from ._parts import Rotor as Rotor
from ._parts import Vehicle as Vehicle
from ._plausibility import vehicle_warnings as vehicle_warnings
from ._writer import save_vehicle as save_vehicle
from ._writer import vehicle_toml as vehicle_toml

__all__ = [
    "Aero",
    "BladeGeometry",
    "Motor",
    "Propeller",
    "Rotor",
    "Vehicle",
    "load_vehicle",
    "preset_names",
    "save_vehicle",
    "vehicle_from_dict",
    "vehicle_toml",
    "vehicle_warnings",
]
