"""Propeller thrust and drag moment (CONVENTIONS.md, "Rotors").

Two models:

* quadratic: ``T = k_thrust Omega^2``, ``Q = k_torque Omega^2``;
* blade element/momentum (BEMT): blade-element lift and drag integrated over
  the span with a uniform induced velocity ``v_i`` that satisfies momentum
  theory, ``T_blade(v_i) = 2 rho A v_i |V_c + v_i|``. The root is found with
  ``casadi.rootfinder`` (Newton), so thrust stays differentiable through the
  implicit-function theorem. ``V_c`` is the axial speed of the air through the
  disc from above (positive climbing); the ``|.|`` form covers the normal working
  state and the windmill-brake state, not the vortex ring in between. With
  ``tip_loss``, Prandtl's factor ``F(r)`` weights the momentum balance,
  ``dT = 4 pi rho F v_i |V_c + v_i| r dr``, which with uniform inflow is the disc
  area replaced by ``A_eff = A - int (1 - F) 2 pi r dr``.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from rotoropt.physics._blade_geometry import BladeGeometry

__all__ = [
    "bemt_rotor",
    "prandtl_tip_loss",
    "quadratic_thrust",
    "quadratic_torque",
    "tip_loss_area",
]

# Eight Gauss-Legendre nodes integrate the smooth spanwise loading to ~1e-10 relative,
# far below the model's own accuracy, at a fixed cost per evaluation.
_GAUSS_NODES, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(8)
# The tip-loss deficit 1 - F grows like sqrt(R - r) at the tip; in u with r = R - (R - r_0) u^2
# it is smooth, and 16 nodes integrate it to ~1e-9 of the disc area.
_TIP_NODES, _TIP_WEIGHTS = np.polynomial.legendre.leggauss(16)


def prandtl_tip_loss(blades, radius_fraction, inflow_angle):
    """Prandtl's tip-loss factor ``F = (2/pi) arccos(exp(-f))``, ``f = B (1 - r)/(2 r |sin phi|)``.

    Parameters
    ----------
    blades : int, number of blades ``B``
    radius_fraction : ``r / R`` in (0, 1]
    inflow_angle : rad, the local inflow angle ``phi`` (either sign: descent flips it)

    Returns
    -------
    F in [0, 1) (numbers or a CasADi expression): 0 at the tip, 1 far inboard.
    """
    # At phi -> 0 the wake sheets are infinitely close (f -> inf, F -> 1); the floor keeps
    # the division finite there without changing F (exp(-f) underflows to 0 long before).
    sine = ca.fmax(ca.fabs(ca.sin(inflow_angle)), 1e-12)
    f = blades * (1 - radius_fraction) / (2 * radius_fraction * sine)
    return 2 / math.pi * ca.acos(ca.exp(-f))


def tip_loss_area(geometry: BladeGeometry, speed, axial):
    """Effective disc area ``A - int_{r_0}^{R} (1 - F) 2 pi r dr`` (m^2) at rotor ``speed``
    (rad/s) and axial inflow ``axial = V_c + v_i`` (m/s), ``r_0`` the root cutout."""
    tip = geometry.diameter / 2
    span = tip - geometry.root_cutout * tip
    deficit = 0
    for node, weight in zip(_TIP_NODES, _TIP_WEIGHTS, strict=True):
        u = (node + 1) / 2  # [0, 1]
        radius = tip - span * u**2
        inflow_angle = ca.atan2(axial, speed * radius)
        loss = 1 - prandtl_tip_loss(geometry.blades, radius / tip, inflow_angle)
        deficit += weight / 2 * loss * 2 * math.pi * radius * 2 * span * u
    return math.pi * tip**2 - deficit


def quadratic_thrust(k_thrust, speed):
    """Thrust (N) of a rotor at ``speed`` (rad/s): ``k_thrust Omega^2``."""
    return k_thrust * speed**2


def quadratic_torque(k_torque, speed):
    """Aerodynamic drag moment (N m) on a rotor at ``speed`` (rad/s): ``k_torque Omega^2``."""
    return k_torque * speed**2


def _blade_angle(geometry: BladeGeometry, radius: float) -> float:
    tip = geometry.diameter / 2
    if geometry.pitch is not None:
        return math.atan(geometry.pitch / (2 * math.pi * radius))
    return geometry.theta_75 + geometry.twist * (radius / tip - 0.75)


def _blade_loads(geometry: BladeGeometry, speed, climb, induced):
    """Thrust (N) and drag moment (N m) of the blades for a given uniform inflow."""
    tip = geometry.diameter / 2
    root = geometry.root_cutout * tip
    half = (tip - root) / 2
    thrust, torque = 0, 0
    for node, weight in zip(_GAUSS_NODES, _GAUSS_WEIGHTS, strict=True):
        radius = root + half * (node + 1)
        tangential = speed * radius
        axial = climb + induced
        inflow_angle = ca.atan2(axial, tangential)
        attack = _blade_angle(geometry, radius) - inflow_angle
        dynamic_pressure = 0.5 * geometry.air_density * (tangential**2 + axial**2)
        lift = dynamic_pressure * geometry.chord * geometry.lift_slope * attack
        drag = dynamic_pressure * geometry.chord * geometry.drag_coefficient
        scale = geometry.blades * weight * half
        thrust += scale * (lift * ca.cos(inflow_angle) - drag * ca.sin(inflow_angle))
        torque += scale * radius * (lift * ca.sin(inflow_angle) + drag * ca.cos(inflow_angle))
    return thrust, torque


def bemt_rotor(geometry: BladeGeometry, name: str = "bemt") -> ca.Function:
    """Blade element/momentum rotor as a CasADi Function.

    Parameters
    ----------
    geometry : BladeGeometry
    name : str
        Name of the returned Function.

    Returns
    -------
    casadi.Function
        ``(speed [rad/s], climb [m/s]) -> (thrust [N], torque [N m], induced [m/s])``,
        where ``climb`` is the axial speed of the air through the disc from above.
    """
    speed, climb, induced = ca.SX.sym("speed"), ca.SX.sym("climb"), ca.SX.sym("induced")
    disc_area = math.pi * (geometry.diameter / 2) ** 2
    rho = geometry.air_density
    thrust, torque = _blade_loads(geometry, speed, climb, induced)
    # Residual in newtons: blade-element thrust minus momentum-theory thrust.
    area = tip_loss_area(geometry, speed, climb + induced) if geometry.tip_loss else disc_area
    residual = thrust - 2 * rho * area * induced * ca.fabs(climb + induced)
    residual_fun = ca.Function("residual", [induced, ca.vertcat(speed, climb)], [residual])
    solver = ca.rootfinder(
        f"{name}_inflow",
        "newton",
        residual_fun,
        {"abstol": 1e-10, "max_iter": 60, "error_on_fail": True},
    )
    loads = ca.Function("loads", [speed, climb, induced], [thrust, torque])

    speed_mx, climb_mx = ca.MX.sym("speed"), ca.MX.sym("climb")
    # Initial guess: ideal momentum theory with the static thrust the blades give at
    # an induced velocity of 3 % of tip speed, typical of hovering propellers.
    static_thrust = ca.fmax(loads(speed_mx, 0, 0.03 * speed_mx * geometry.diameter / 2)[0], 0)
    hover_induced = ca.sqrt(static_thrust / (2 * rho * disc_area))
    guess = -climb_mx / 2 + ca.sqrt((climb_mx / 2) ** 2 + hover_induced**2)
    guess = ca.if_else(
        climb_mx < -2 * hover_induced,
        -climb_mx / 2 - ca.sqrt(ca.fmax((climb_mx / 2) ** 2 - hover_induced**2, 0)),
        guess,
    )
    solved = solver(guess, ca.vertcat(speed_mx, climb_mx))
    thrust_mx, torque_mx = loads(speed_mx, climb_mx, solved)
    return ca.Function(
        name,
        [speed_mx, climb_mx],
        [thrust_mx, torque_mx, solved],
        ["speed", "climb"],
        ["thrust", "torque", "induced"],
    )
