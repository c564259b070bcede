"""Exact linearisation of the model at a trim, as a named ``control.StateSpace``.

``A`` and ``B`` are CasADi's algorithmic Jacobians of :attr:`Model.dynamics_wind`
(or :attr:`Model.dynamics_motors_wind`), evaluated at the trim: exact to
rounding, no finite differences. In forward flight and in a turn the position
(and the yaw of a turn) moves by construction; the model is then the
linearisation about that steady trajectory, and only the remaining rates must
vanish for the point to count as an equilibrium.
"""

from __future__ import annotations

import math
import warnings
from typing import Literal

import control
import numpy as np

from rotoropt.analysis._trim import Trim
from rotoropt.errors import NonEquilibriumWarning
from rotoropt.model._model import Model
from rotoropt.model._resolve import as_model
from rotoropt.physics._rigid_body import N_BODY_STATES
from rotoropt.vehicle._parts import Vehicle

__all__ = ["WRENCH_NAMES", "linearize"]

WRENCH_NAMES = ("T", "M_x", "M_y", "M_z")
"""Names of the virtual inputs: total thrust (N, up positive) and body moments (N m)."""

# A trim solves to ~1e-12; a point further than 1e-6 (m/s^2, rad/s^2) from its prescribed
# rates was not produced by trim() and is worth a warning.
_EQUILIBRIUM_TOLERANCE = 1e-6

InputKind = Literal["rotor_speed", "voltage", "wrench"]


def linearize(
    vehicle_or_model: Vehicle | Model,
    trim: Trim,
    *,
    inputs: InputKind = "rotor_speed",
    discrete_dt: float | None = None,
) -> control.StateSpace:
    """Linear model ``dx/dt = A dx + B du`` (or its zero-order-hold discretisation) at a trim.

    Parameters
    ----------
    vehicle_or_model : Vehicle or Model
    trim : Trim
        The operating point, usually from :func:`rotoropt.trim`; its wind is used.
    inputs : {"rotor_speed", "voltage", "wrench"}
        ``"rotor_speed"``: the n rotor speeds (rad/s), 12 states.
        ``"voltage"``: motor voltages (V) with motor dynamics, 12 + n states
        (the rotor speeds ``Omega_i`` become states).
        ``"wrench"``: the virtual inputs ``[T (N), M_x, M_y, M_z (N m)]`` mapped to rotor
        speeds by ``Omega^2 = Omega_0^2 + A^+ (D - A Omega_0^2)`` (``A`` the allocation matrix),
        so that ``B = B_Omega dOmega/dD`` at the trim.
    discrete_dt : float, s, optional
        Sample time of a zero-order-hold discretisation; continuous when omitted.

    Returns
    -------
    control.StateSpace
        States, inputs and outputs named after the model (``C = I``, ``D = 0``: the
        outputs are the states). The deviations are from the trim's state and input.

    Raises
    ------
    ValueError
        An unknown ``inputs`` or a ``discrete_dt`` that is not a positive, finite time.

    Warns
    -----
    NonEquilibriumWarning
        When ``trim`` is not an equilibrium (beyond its prescribed position and yaw
        rates); the message gives ``|x_dot|`` and the state that moves most.
    """
    model = as_model(vehicle_or_model)
    _check_arguments(model, trim, discrete_dt)
    a, b, state_names, input_names, rate = _jacobians(model, trim, inputs)
    _check_equilibrium(model, trim, rate, state_names)
    n_x = a.shape[0]
    system = control.ss(
        a,
        b,
        np.eye(n_x),
        np.zeros((n_x, b.shape[1])),
        states=list(state_names),
        inputs=list(input_names),
        outputs=list(state_names),
        name=f"{model.vehicle.name} ({trim.condition.kind})",
    )
    if discrete_dt is None:
        return system
    return control.c2d(system, float(discrete_dt), method="zoh", name=system.name)


def _check_arguments(model: Model, trim: Trim, discrete_dt) -> None:
    if discrete_dt is not None and not (
        isinstance(discrete_dt, int | float) and math.isfinite(discrete_dt) and discrete_dt > 0
    ):
        raise ValueError(
            f"discrete_dt = {discrete_dt!r}: the sample time must be a positive time (s)"
        )
    if trim.rotor_speed.shape != (model.n_rotors,):
        raise ValueError(
            f"trim has {trim.rotor_speed.shape[0]} rotor speeds; {model.vehicle.name} has "
            f"{model.n_rotors} rotors"
        )


def _jacobians(model: Model, trim: Trim, inputs: str):
    if inputs == "voltage":
        f, x0, u0 = model.dynamics_motors_wind_jacobian, trim.x_motors, trim.voltage
        states, names = model.motor_state_names, model.voltage_names
    elif inputs in ("rotor_speed", "wrench"):
        f, x0, u0 = model.dynamics_wind_jacobian, trim.state, trim.rotor_speed
        states, names = model.state_names, model.rotor_speed_names
    else:
        raise ValueError(
            f"inputs = {inputs!r}: choose 'rotor_speed', 'voltage' (motor dynamics) or 'wrench'"
        )
    a, b, rate = (np.asarray(v, dtype=float) for v in f(x0, u0, np.asarray(trim.wind, float)))
    rate = rate.ravel()
    if inputs == "wrench":
        omega = np.asarray(trim.rotor_speed, dtype=float)
        if np.any(omega <= 0):
            raise ValueError(
                f"rotor speeds {omega.tolist()} rad/s: a stopped rotor has no wrench "
                "linearisation (Omega = sqrt(Omega^2) is not differentiable at 0); use "
                "inputs='rotor_speed'"
            )
        # Omega = sqrt(Omega_0^2 + A^+ (D - D_0)) about the trim: dOmega/dD = A^+ / (2 Omega_0).
        b = b @ (np.linalg.pinv(model.allocation) / (2 * omega[:, None]))
        names = WRENCH_NAMES
    return a, b, states, names, rate


def _check_equilibrium(model: Model, trim: Trim, rate: np.ndarray, names) -> None:
    prescribed = np.zeros(rate.shape[0])
    prescribed[:N_BODY_STATES] = trim.state_rate
    deviation = rate - prescribed
    size = float(np.linalg.norm(deviation))
    if not np.isfinite(size):
        raise ValueError(f"the model is not finite at the trim state {trim.state.tolist()}")
    if size > _EQUILIBRIUM_TOLERANCE:
        k = int(np.argmax(np.abs(deviation)))
        warnings.warn(
            f"linearising {model.vehicle.name} at a point that is not an equilibrium: "
            f"|x_dot - x_dot_trim| = {size:.3g} (largest: d{names[k]}/dt off by "
            f"{deviation[k]:.3g}); the linear model has a constant drift term it leaves out",
            NonEquilibriumWarning,
            stacklevel=3,
        )
