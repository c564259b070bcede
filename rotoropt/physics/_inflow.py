"""Momentum-theory inflow and rotor torque of a quadratic rotor outside hover.

``k_torque Omega^2`` is the rotor's hover calibration (CONVENTIONS.md, "Rotor power outside
hover"). With a disc area ``A`` momentum theory adds the change in induced and axial power:

    Q = k_torque Omega^2 + T (v_i + v_perp - v_h) / Omega,   v_h = sqrt(T / (2 rho A)),

with ``T = k_thrust Omega^2`` (so ``T / Omega = k_thrust Omega``, no division), ``v_perp`` the
air speed through the disc along the thrust axis (positive climbing) and ``v_par`` the speed
in the disc plane. In units of ``v_h`` (``lambda = v_i / v_h``, ``eta = v_perp / v_h``,
``mu = v_par / v_h``) Glauert's equation is ``lambda = 1 / sqrt(mu^2 + (eta + lambda)^2)``.

Glauert's equation holds while the air crosses the disc in one direction. In descent at low
``mu`` it has up to three roots, and near ``eta + lambda = 0`` (the vortex-ring state) none is
physical. We close it empirically: with ``w = eta + lambda`` (the net flow through the disc),

    lambda = 1 / sqrt(mu^2 + w^2 + a(eta) b(w)),

where ``b(w) = B (1 - ((w - w_c)/h)^2)^3`` on ``|w - w_c| < h`` (zero elsewhere) is a C2 bump
that keeps the flow finite where ``w`` changes sign, and ``a(eta)`` a C2 step from 0 at
``eta = 0`` to 1 at ``eta = -0.2`` switches it on in descent only. So the closure is exactly
Glauert's equation in hover, climb and level or propulsive forward flight (``eta >= 0``). B, w_c
and h are fitted (least squares, 41 points) to Leishman's empirical vortex-ring curve,
Principles of Helicopter Aerodynamics, 2nd ed. (2006), sec. 2.14, ``v_i/v_h = kappa + k1 x +
k2 x^2 + k3 x^3 + k4 x^4`` on ``-2 <= x = V_c/v_h <= 0`` (kappa 1.15, k1 -1.125, k2 -1.372,
k3 -1.718, k4 -0.655), divided by kappa because the hover calibration already holds the
hover losses. In axial flow the closure follows that curve within 0.14 v_h, is exact momentum
theory for ``eta >= -0.21`` and is exactly the windmill-brake branch for ``eta <= -2.06``.
With the bump on, ``eta(w) = w - lambda(w)`` is strictly increasing (slope >= 0.14, checked in
tests), so for each flight condition there is exactly one root, and ``lambda`` is a smooth
(C2) function of ``(mu, eta)``.

The root is found with a fixed number of Newton steps on ``w`` from a closed-form start,
``w_0 = eta + 1 / sqrt(mu^2 + (eta + lambda_ax)^2)`` with ``lambda_ax = -eta/2 +
sqrt(eta^2/4 + 1)`` (the exact solution in hover and axial climb). The result is an ordinary
CasADi expression: cheap, and differentiable exactly by trim, linearisation and MPC.
"""

from __future__ import annotations

import math

import casadi as ca

__all__ = ["DEFAULT_AIR_DENSITY", "induced_ratio", "momentum_torque"]

DEFAULT_AIR_DENSITY = 1.225
"""ISA sea-level air density (kg/m^3), used when a vehicle file gives no ``air_density``."""

# Fitted to Leishman's curve (see the module docstring); tests/test_inflow.py checks the fit,
# the single root and the slope margin of the closure with these values.
_BUMP_HEIGHT = 0.36
_BUMP_CENTRE = -0.18
_BUMP_HALF_WIDTH = 1.08
# The closure switches on between eta = 0 and eta = -0.2; in axial flow the bump starts at
# eta = -0.22, so the switch changes nothing there and keeps eta >= 0 exactly Glauert's.
_DESCENT_ONSET = 0.2
NEWTON_STEPS = 8
"""Newton steps on Glauert's equation: 3 converge (to 6e-14) wherever v_perp >= 0, 7 reach
7e-16 (relative to max(1, |eta|)) on a grid of mu in [0, 1000], eta in [-1000, 1000]; one more
is margin (tests/test_inflow.py samples the range with hypothesis)."""
# v_h = sqrt(T/(2 rho A) + floor^2): finite ratios when a rotor stops (T = 0). 1e-6 m/s moves
# v_h by 1e-13 m/s at 1 m/s; the torque term is multiplied by k_thrust Omega = 0 there anyway.
_HOVER_FLOOR = 1e-6


def _descent(eta):
    s = ca.fmin(ca.fmax(-eta / _DESCENT_ONSET, 0), 1)
    return s**3 * (10 - 15 * s + 6 * s**2)


def _flow_residual(w, mu_squared, eta):
    """``w - eta - lambda(w)``: zero at the solution, strictly increasing in ``w``."""
    x = (w - _BUMP_CENTRE) / _BUMP_HALF_WIDTH
    bump = _BUMP_HEIGHT * ca.fmax(1 - x**2, 0) ** 3
    return w - eta - 1 / ca.sqrt(mu_squared + w**2 + _descent(eta) * bump)


def _newton_step(w, mu_squared, eta, descent):
    """One Newton step on :func:`_flow_residual`, written out (``descent = a(eta)``, fixed
    during the solve) so that each step costs about twenty operations."""
    x = (w - _BUMP_CENTRE) / _BUMP_HALF_WIDTH
    q = ca.fmax(1 - x**2, 0)
    a_bump = descent * _BUMP_HEIGHT * q**2
    inverse = 1 / ca.sqrt(mu_squared + w**2 + a_bump * q)
    # d/dw of the square: 2 w + a B 3 q^2 (-2 x / h).
    slope = 1 + (w - 3 * a_bump * x / _BUMP_HALF_WIDTH) * inverse**3
    return w - (w - eta - inverse) / slope


def induced_ratio(mu_squared, eta, steps: int = NEWTON_STEPS):
    """Induced velocity in units of the hover value, ``lambda = v_i / v_h`` (-).

    Parameters
    ----------
    mu_squared : expression
        ``(v_par / v_h)^2``, the squared in-plane air speed over the hover induced velocity.
    eta : expression
        ``v_perp / v_h``, the axial air speed through the disc (positive climbing).
    steps : int
        Newton steps (fixed, so the expression has a fixed size).

    Returns
    -------
    expression
        ``lambda``: exactly 1 in hover, Glauert's root for ``eta >= 0``, the empirical closure
        in descent (module docstring).
    """
    axial = -eta / 2 + ca.sqrt(eta**2 / 4 + 1)
    w = eta + 1 / ca.sqrt(mu_squared + (eta + axial) ** 2)
    descent = _descent(eta)
    for _ in range(steps):
        w = _newton_step(w, mu_squared, eta, descent)
    return w - eta


def momentum_torque(
    k_torque, k_thrust, diameter, air_density, speed, air_velocity, steps: int = NEWTON_STEPS
):
    """Rotor drag moment with momentum-theory inflow, and the inflow itself.

    Parameters
    ----------
    k_torque, k_thrust : scalar, N m/(rad/s)^2 and N/(rad/s)^2
        Hover calibration ``Q = k_torque Omega^2``, ``T = k_thrust Omega^2``.
    diameter, air_density : scalar, m and kg/m^3
    speed : scalar, rad/s
    air_velocity : (3,) expression, m/s
        Velocity of the rotor hub relative to the air, body axes (FRD; thrust along -b3).
    steps : int
        Newton steps of :func:`induced_ratio`.

    Returns
    -------
    tuple
        ``(torque [N m], v_i [m/s], v_h [m/s], v_perp [m/s])``.
    """
    thrust = k_thrust * speed**2
    area = math.pi / 4 * diameter**2
    hover = ca.sqrt(thrust / (2 * air_density * area) + _HOVER_FLOOR**2)
    # The hub moving along -b3 (climbing) means air flowing through the disc along +b3.
    axial = -air_velocity[2]
    in_plane_squared = air_velocity[0] ** 2 + air_velocity[1] ** 2
    induced = hover * induced_ratio(in_plane_squared / hover**2, axial / hover, steps)
    torque = k_torque * speed**2 + k_thrust * speed * (induced + axial - hover)
    return torque, induced, hover, axial
