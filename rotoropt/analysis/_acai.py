"""Control authority at hover under rotor degradation and failure (ACAI).

The available control authority index of Du, Quan, Yang and Cai, "Controllability
Analysis for Multirotor Helicopter Rotor Degradation and Failure", J. Guidance,
Control, and Dynamics 38(5), 2015 (arXiv:1403.5986). With per-rotor thrusts
``f_i`` in ``[0, eta_i f_max_i]`` (``eta_i`` the effectiveness: 1 healthy, 0 failed)
the attainable wrenches ``[T, M_x, M_y, M_z] = B_f f`` form a zonotope ``Omega``;
``B_f`` is the allocation matrix per unit thrust. The ACAI is the signed distance
from the hover wrench ``G = [m g, 0, 0, 0]`` to the boundary of ``Omega``: positive
inside (hover is controllable, with that much authority to spare in every
direction), zero or negative when some direction of the wrench cannot be
produced around hover. Units are mixed, N and N m, as in the paper.

``Omega``'s facets are parallel pairs whose normals are orthogonal to three
columns of ``B_f``; all ``C(n, 3)`` triples are enumerated, which is exact.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from rotoropt.analysis._trim import FlightCondition, Trimmer
from rotoropt.errors import TrimError
from rotoropt.model._model import Model
from rotoropt.model._resolve import as_model
from rotoropt.physics._rigid_body import N_BODY_STATES
from rotoropt.vehicle._parts import Vehicle

__all__ = ["FailureAuthority", "acai", "failure_analysis", "thrust_allocation"]


def _model(vehicle_or_model: Vehicle | Model) -> Model:
    return as_model(vehicle_or_model)


def thrust_allocation(model: Model) -> tuple[np.ndarray, np.ndarray]:
    """``B_f`` (4, n), the wrench per newton of each rotor's thrust, and ``f_max`` (n,), N.

    ``B_f`` is the model's allocation matrix with each column divided by its thrust
    coefficient; ``f_max`` is each rotor's thrust at ``omega_max`` (the motor at ``v_max``).
    """
    model = _model(model)
    allocation = model.allocation
    _, _, thrust, _ = model.wrench(np.zeros(N_BODY_STATES), model.omega_max, np.zeros(3))
    return allocation / allocation[0], np.asarray(thrust, dtype=float).ravel()


def _effectiveness(model: Model, effectiveness) -> np.ndarray:
    n = model.n_rotors
    if effectiveness is None:
        return np.ones(n)
    eta = np.asarray(effectiveness, dtype=float).ravel()
    if eta.shape != (n,) or not np.all((eta >= 0) & (eta <= 1)):
        raise ValueError(
            f"effectiveness = {eta.tolist()}: needs {n} values in [0, 1] "
            "(1 healthy, 0 failed), one per rotor"
        )
    return eta


def acai(vehicle_or_model: Vehicle | Model, effectiveness=None) -> float:
    """Available control authority index at hover (N and N m mixed, as in Du et al. 2015).

    Parameters
    ----------
    vehicle_or_model : Vehicle or Model
    effectiveness : (n,) array in [0, 1], optional
        Fraction of each rotor's maximum thrust still available (1 healthy, 0 failed);
        all ones by default.

    Returns
    -------
    float
        Distance from ``G = [m g, 0, 0, 0]`` to the boundary of the attainable wrench
        set: positive means hover is controllable, ``<= 0`` that it is not.
    """
    model = _model(vehicle_or_model)
    eta = _effectiveness(model, effectiveness)
    b_f, f_max = thrust_allocation(model)
    upper = eta * f_max
    centre = b_f @ (upper / 2)
    offset = np.array([model.vehicle.weight, 0.0, 0.0, 0.0]) - centre
    best = np.inf
    for triple in itertools.combinations(range(model.n_rotors), 3):
        columns = b_f[:, triple]
        u, s, _ = np.linalg.svd(columns, full_matrices=True)
        # A triple of nearly parallel columns spans no facet; skip it.
        if s[-1] <= 1e-9 * s[0]:
            continue
        normal = u[:, 3]
        half_width = 0.5 * np.sum(np.abs(normal @ b_f) * upper)
        best = min(best, half_width - abs(normal @ offset))
    return float(best)


@dataclass(frozen=True, eq=False)
class FailureAuthority:
    """One row of :func:`failure_analysis`."""

    rotor: int
    """The degraded or failed rotor, numbered from 1 as in the vehicle file."""
    effectiveness: float
    """Its remaining fraction of maximum thrust (0 = failed)."""
    acai: float
    """Available control authority index with this rotor degraded (N, N m)."""
    controllable: bool
    """ACAI > 0: hover is controllable in every axis."""
    can_hover: bool
    """The hover wrench is attainable at all (ACAI >= 0, within rounding)."""
    rotor_speed: np.ndarray | None
    """Minimum-power hover rotor speeds (n,), rad/s, when a hover trim exists; else None."""
    power: float | None
    """Electrical power of that hover (W)."""

    def to_dict(self) -> dict:
        return {
            "rotor": self.rotor,
            "effectiveness": self.effectiveness,
            "acai": self.acai,
            "controllable": self.controllable,
            "can_hover": self.can_hover,
            "rotor_speed": None if self.rotor_speed is None else self.rotor_speed.tolist(),
            "power": self.power,
        }


def failure_analysis(
    vehicle_or_model: Vehicle | Model, *, effectiveness: float = 0.0
) -> tuple[FailureAuthority, ...]:
    """ACAI and hover trim with each rotor in turn degraded to ``effectiveness``.

    Parameters
    ----------
    vehicle_or_model : Vehicle or Model
    effectiveness : float in [0, 1]
        What is left of the degraded rotor's maximum thrust; 0 (default) is a failure.

    Returns
    -------
    tuple of FailureAuthority
        One per rotor, in the vehicle's order.
    """
    model = _model(vehicle_or_model)
    n = model.n_rotors
    if not 0 <= effectiveness <= 1:
        raise ValueError(f"effectiveness = {effectiveness!r}: must be in [0, 1]")
    # Rounding in the facet sums is ~1e-15 of the weight; 1e-9 of it separates sign from noise.
    tolerance = 1e-9 * model.vehicle.weight
    trimmer = Trimmer(model)
    rows = []
    for i in range(n):
        eta = np.ones(n)
        eta[i] = effectiveness
        index = acai(model, eta)
        speeds, power = None, None
        if index >= -tolerance:
            upper = model.omega_max.copy()
            upper[i] *= np.sqrt(effectiveness)
            try:
                hover = trimmer.solve(FlightCondition(), omega_upper=upper)
                speeds, power = hover.rotor_speed, hover.power
            except TrimError:
                pass
        rows.append(
            FailureAuthority(
                rotor=i + 1,
                effectiveness=float(effectiveness),
                acai=index,
                controllable=index > tolerance,
                can_hover=index >= -tolerance,
                rotor_speed=speeds,
                power=power,
            )
        )
    return tuple(rows)
