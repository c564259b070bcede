"""Trim a vehicle in a steady flight condition: :func:`trim`, the one-call form of
:class:`~rotoropt.analysis.Trimmer` (the solver, in :mod:`rotoropt.analysis._trimmer`)."""

from __future__ import annotations

import numpy as np

from rotoropt._util.checks import angle
from rotoropt.analysis._trim_point import FlightCondition, Trim
from rotoropt.analysis._trimmer import Trimmer
from rotoropt.model._model import Model
from rotoropt.model._resolve import as_model
from rotoropt.vehicle._parts import Vehicle

__all__ = ["FlightCondition", "Trim", "Trimmer", "trim"]


def trim(
    vehicle_or_model: Vehicle | Model | Trimmer,
    *,
    yaw: float | None = None,
    climb: float = 0.0,
    forward: float = 0.0,
    heading: float = 0.0,
    turn_radius: float | None = None,
    wind=(0.0, 0.0, 0.0),
) -> Trim:
    """Trim a vehicle in a steady flight condition.

    Parameters
    ----------
    vehicle_or_model : Vehicle, Model or Trimmer
        Pass a :class:`Trimmer` to reuse its built problems over many trims.
    yaw : float, rad, optional
        Body yaw in radians, within one full turn ([-2 pi, 2 pi]; a larger value, such as
        90 meant as degrees, is refused); by default the vehicle faces its ``heading``.
    climb : float, m/s
        Climb rate, up positive (negative descends).
    forward : float, m/s
        Horizontal ground speed along ``heading`` (the airspeed when there is no wind).
    heading : float, rad
        Ground track in radians from north towards east, within [-2 pi, 2 pi].
    turn_radius : float, m, optional
        A steady coordinated turn of this radius (positive right, negative left);
        bank angle and yaw rate ``forward / turn_radius`` follow.
    wind : (3,) array, m/s
        Wind velocity in NED (the air's velocity over the ground).

    Returns
    -------
    Trim
        For more than four rotors, the trim with the least electrical power.

    Raises
    ------
    TrimError
        An unsteady or non-finite condition, or one the motors cannot hold; the
        message gives the thrust needed and the most the motors give at ``v_max``.
    """
    yaw = None if yaw is None else angle(yaw, "yaw")
    heading = angle(heading, "heading")
    if isinstance(vehicle_or_model, Trimmer):
        trimmer = vehicle_or_model
    else:
        model = as_model(vehicle_or_model)
        # The problems are built once per model; Trimmer.solve keeps no state between solves.
        trimmer = model.derived("trimmer", lambda: Trimmer(model))
    condition = FlightCondition(
        yaw=heading if yaw is None else float(yaw),
        climb=float(climb),
        forward=float(forward),
        heading=float(heading),
        turn_radius=None if turn_radius is None else float(turn_radius),
        wind=tuple(float(w) for w in np.asarray(wind, dtype=float).ravel()),
    )
    return trimmer.solve(condition)
