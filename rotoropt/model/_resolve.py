"""One way to name a vehicle: a preset name, a vehicle-file path, a Vehicle or a Model.

Every public entry point passes its vehicle argument through :func:`as_model` (or
:func:`as_vehicle`). Models are memoised per Vehicle: a Vehicle is a frozen, hashable
dataclass, and a Model is a function of it and its ``rotor_inertia`` flag alone, so two
equal Vehicles can share one Model (and everything built on it: trimmers, closed loops,
compiled code). The cache holds default Models (rotor inertia on) and keys on the flag
too, so a Model without rotor inertia is never handed out for one with it.
"""

from __future__ import annotations

from collections import OrderedDict
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rotoropt.model._model import Model
    from rotoropt.vehicle._parts import Vehicle

__all__ = ["MODEL_CACHE_SIZE", "as_model", "as_vehicle", "clear_model_cache"]

#: How many Models :func:`as_model` keeps. A Model with its closed loops holds a few MB of
#: CasADi graphs; eight covers a study over every preset without growing without bound.
MODEL_CACHE_SIZE = 8

_MODELS: OrderedDict = OrderedDict()


def _describe(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def as_vehicle(vehicle: Vehicle | Model | str | Path, *, name: str = "vehicle") -> Vehicle:
    """The :class:`Vehicle` named by a preset name, a file path, a Vehicle or a Model.

    Raises
    ------
    VehicleError
        For an unknown preset, a missing or invalid file, or a value of another type.
    """
    from rotoropt.errors import VehicleError
    from rotoropt.model._model import Model
    from rotoropt.vehicle._parts import Vehicle

    if isinstance(vehicle, Vehicle):
        return vehicle
    if isinstance(vehicle, Model):
        return vehicle.vehicle
    if isinstance(vehicle, str | Path) and str(vehicle).strip():
        from rotoropt.vehicle._file import load_vehicle

        return load_vehicle(vehicle)
    raise VehicleError(
        f"{name} = {_describe(vehicle)}: expected a preset name (see rotoropt.preset_names()), "
        "the path of a vehicle TOML file, a Vehicle or a Model"
    )


def as_model(vehicle: Vehicle | Model | str | Path, *, name: str = "vehicle") -> Model:
    """The :class:`Model` of ``vehicle`` (see :func:`as_vehicle`), memoised per Vehicle.

    A Model passed in is returned as it is. Otherwise the Model of an equal Vehicle built
    before is reused (the last :data:`MODEL_CACHE_SIZE` are kept), so repeated calls
    with the same Vehicle or preset name do not rebuild the CasADi model.
    """
    from rotoropt.model._model import Model

    if isinstance(vehicle, Model):
        return vehicle
    resolved = as_vehicle(vehicle, name=name)
    key = (resolved, True)  # (Vehicle, rotor_inertia): the entry points build default Models
    model = _MODELS.get(key)
    if model is None:
        model = Model(resolved, rotor_inertia=key[1])
        _MODELS[key] = model
        while len(_MODELS) > MODEL_CACHE_SIZE:
            _MODELS.popitem(last=False)
    else:
        _MODELS.move_to_end(key)
    return model


def clear_model_cache() -> None:
    """Forget the memoised Models (they are freed once nothing else holds them)."""
    _MODELS.clear()
