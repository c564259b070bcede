"""The vehicle's numbers as one flat parameter vector ``p``.

The model's expressions are built once on a symbolic ``p``; evaluating them at
:attr:`ParameterLayout.values` gives the nominal vehicle, and keeping ``p``
symbolic lets later work differentiate with respect to mass, inertia or any
coefficient (robust tuning, identification, sensitivity studies).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from rotoropt.vehicle._parts import Vehicle

__all__ = ["ModelParameters", "ParameterLayout", "parameter_layout"]

_PER_ROTOR = (
    "arm",
    "angle",
    "height",
    "k_thrust",
    "k_torque",
    "k_e",
    "k_tau",
    "resistance",
    "k_df",
    "rotor_inertia",
    "v_max",
    "diameter",
    "air_density",
)
_INERTIA = (
    ("I_xx", 0, 0),
    ("I_yy", 1, 1),
    ("I_zz", 2, 2),
    ("I_xy", 0, 1),
    ("I_xz", 0, 2),
    ("I_yz", 1, 2),
)


@dataclass(frozen=True)
class ModelParameters:
    """Vehicle parameters as numbers or CasADi expressions; per-rotor fields are (n,) columns."""

    mass: object
    gravity: object
    inertia: object
    arm: object
    angle: object
    height: object
    k_thrust: object
    k_torque: object
    k_e: object
    k_tau: object
    resistance: object
    k_df: object
    rotor_inertia: object
    v_max: object
    diameter: object
    """Propeller diameters (m); 0 where a propeller gives none."""
    air_density: object
    drag: object
    rotor_drag: object


@dataclass(frozen=True)
class ParameterLayout:
    """Names and nominal values of the entries of ``p``."""

    names: tuple[str, ...]
    """One name per entry, e.g. ``"mass"``, ``"I_xy"``, ``"k_thrust[2]"``."""
    values: np.ndarray
    """Nominal values, SI units, shape ``(len(names),)``."""
    n_rotors: int

    def index(self, name: str) -> int:
        """Position of ``name`` in ``p``; raises :class:`KeyError` listing the names."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no parameter {name!r}; parameters are {list(self.names)}") from None

    def unpack(self, p) -> ModelParameters:
        """Split a parameter vector (numbers or expression) into named fields."""
        at = {name: k for k, name in enumerate(self.names)}
        n = self.n_rotors

        def column(field: str):
            return ca.vertcat(*[p[at[f"{field}[{i}]"]] for i in range(n)])

        inertia = [[None] * 3 for _ in range(3)]
        for name, row, col in _INERTIA:
            inertia[row][col] = inertia[col][row] = p[at[name]]
        return ModelParameters(
            mass=p[at["mass"]],
            gravity=p[at["gravity"]],
            inertia=ca.vertcat(*[ca.horzcat(*row) for row in inertia]),
            drag=ca.vertcat(p[at["drag_x"]], p[at["drag_y"]], p[at["drag_z"]]),
            rotor_drag=p[at["rotor_drag"]],
            **{field: column(field) for field in _PER_ROTOR},
        )


def parameter_layout(vehicle: Vehicle, k_thrust=None, k_torque=None) -> ParameterLayout:
    """The parameter layout of ``vehicle``, optionally with effective rotor coefficients.

    ``k_thrust`` and ``k_torque`` (n,) replace the file's coefficients, which the
    model does for blade-element rotors (their static coefficients come from the
    blade-element solve, so that allocation and physics agree).
    """
    names: list[str] = ["mass", "gravity"]
    values: list[float] = [vehicle.mass, vehicle.gravity]
    inertia = vehicle.inertia_matrix
    for name, row, col in _INERTIA:
        names.append(name)
        values.append(inertia[row, col])
    for field in _PER_ROTOR:
        for i, rotor in enumerate(vehicle.rotors):
            names.append(f"{field}[{i}]")
            values.append(_rotor_value(rotor, field, i, k_thrust, k_torque))
    names += ["drag_x", "drag_y", "drag_z", "rotor_drag"]
    values += [*vehicle.aero.drag, vehicle.aero.rotor_drag]
    return ParameterLayout(tuple(names), np.array(values, dtype=float), vehicle.n_rotors)


def _rotor_value(rotor, field: str, i: int, k_thrust, k_torque) -> float:
    if field == "k_thrust":
        return rotor.propeller.k_thrust if k_thrust is None else float(k_thrust[i])
    if field == "k_torque":
        return rotor.propeller.k_torque if k_torque is None else float(k_torque[i])
    if field == "k_tau":
        return rotor.motor.torque_constant
    if field == "diameter":
        return rotor.propeller.diameter or 0.0
    if field == "air_density":
        return rotor.propeller.air_density
    if hasattr(rotor, field):
        return float(getattr(rotor, field))
    return float(getattr(rotor.motor, field))
