"""Hover figure of merit: ideal (momentum-theory) power over the model's shaft power."""

from __future__ import annotations

import math

import numpy as np

from rotoropt.analysis._allocation import hover_rotor_speeds
from rotoropt.model._model import Model
from rotoropt.physics._rigid_body import N_BODY_STATES

__all__ = ["figure_of_merit"]


def figure_of_merit(model: Model) -> np.ndarray:
    """Figure of merit of each rotor (n,) at the hover speeds, NaN where it is undefined.

    ``FM = T^{3/2} / sqrt(2 rho A) / (Q Omega)``: the ideal induced power of momentum
    theory for the rotor's hover thrust ``T`` over the shaft power ``Q Omega`` of the
    model (blade-element or quadratic), with ``A`` the disc area and ``rho`` the air
    density of the rotor's blade geometry, or of its ``diameter`` and ``air_density``
    (a quadratic propeller with momentum-theory torque). A rotor without a diameter has
    no disc area, so its entry is NaN.
    """
    omega = hover_rotor_speeds(model)
    _, _, thrust, torque = model.wrench(np.zeros(N_BODY_STATES), omega, np.zeros(3))
    thrust, torque = (np.asarray(v, dtype=float).ravel() for v in (thrust, torque))
    merit = np.full(model.n_rotors, np.nan)
    for i, rotor in enumerate(model.vehicle.rotors):
        disc = rotor.propeller.geometry or rotor.propeller  # both carry diameter, air_density
        if disc.diameter is None:
            continue
        area = math.pi * (disc.diameter / 2) ** 2
        ideal = thrust[i] ** 1.5 / math.sqrt(2 * disc.air_density * area)
        merit[i] = ideal / (torque[i] * omega[i])
    return merit
