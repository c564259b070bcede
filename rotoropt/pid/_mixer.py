"""Saturating, prioritised control allocation as CasADi expressions.

From a wanted wrench ``[T_total, M_x, M_y, M_z]`` to squared rotor speeds inside
``[omega_min^2, omega_max^2]``, in closed form (no iterations), so that it runs
inside the compiled closed loop and can be differentiated almost everywhere.

Priority, when the wrench is out of reach: roll and pitch first, then thrust, then
yaw. Stage A scales the roll/pitch moment by the largest ``s_rp`` in [0, 1] for
which some collective thrust fits every rotor inside its bounds, then takes the
thrust closest to the wanted one among those that fit. Stage B adds the yaw
correction along the pure-yaw direction, scaled by the largest ``s_yaw`` in [0, 1]
that keeps every rotor in bounds. Roll/pitch and thrust come from the minimum-norm
solution of the first three rows (yaw left free), so yaw never costs thrust.

Failed or degraded rotors (``health`` 0..1, the thrust effectiveness, assumed
known) enter as ``A diag(health)``: a failed rotor's column is zero and its row of
the (row-normalised, slightly regularised) pseudo-inverse is zero, so the others
carry the load.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

__all__ = ["MixerOutput", "REGULARISATION", "pseudo_inverses", "prioritised_allocation"]

REGULARISATION = 1e-9
"""Tikhonov term added to ``B B^T`` of the row-normalised allocation (dimensionless)."""

_TINY = 1e-9


@dataclass(frozen=True)
class MixerOutput:
    """Squared rotor speeds and how far each priority level was met (expressions)."""

    squared: object
    """(n,) Omega^2, (rad/s)^2, inside the bounds."""
    wrench: object
    """(4,) the wrench ``A diag(health) squared`` delivers."""
    roll_pitch_scale: object
    """s_rp in [0, 1]: share of the roll/pitch moment delivered."""
    thrust: object
    """Collective thrust delivered by stage A, N."""
    yaw_scale: object
    """s_yaw in [0, 1]: share of the missing yaw moment delivered."""


def _normalised_pinv(a, rows):
    """``B^T (B B^T + eps I)^-1 S`` with ``S`` scaling each row of ``a`` to unit norm."""
    scale = 1 / ca.sqrt(ca.fmax(ca.sum2(a * a), 1e-200))  # a zero row: every rotor failed
    b = a * ca.repmat(scale, 1, a.shape[1])
    gram = b @ b.T + REGULARISATION * ca.DM.eye(rows)
    return b.T @ ca.solve(gram, ca.diag(scale))


def pseudo_inverses(allocation, health):
    """The mixer matrices for ``A`` (4, n) and ``health`` (n,).

    Returns ``(a_eff, p3, yaw_dir)``: ``A diag(health)`` (4, n); the min-norm inverse of
    its first three rows (n, 3) for ``[T, M_x, M_y]``; the pure-yaw direction (n,),
    Omega^2 per N m of ``M_z`` with no thrust or roll/pitch moment.
    """
    n = allocation.shape[1]
    a_eff = allocation * ca.repmat(ca.reshape(health, 1, n), 4, 1)
    p3 = _normalised_pinv(a_eff[:3, :], 3)
    yaw_dir = _normalised_pinv(a_eff, 4)[:, 3]
    return a_eff, p3, yaw_dir


def prioritised_allocation(allocation, wrench, health, lower, upper) -> MixerOutput:
    """Allocate ``wrench`` (4,) with priorities roll/pitch > thrust > yaw.

    Parameters
    ----------
    allocation : (4, n) expression
        ``A`` of the controller's model (CONVENTIONS.md, "Allocation").
    wrench : (4,) expression
        ``[T_total (N), M_x, M_y, M_z (N m)]``.
    health : (n,) expression
        Thrust effectiveness of each rotor, 1 healthy, 0 failed.
    lower, upper : (n,) expressions
        Bounds on Omega^2, (rad/s)^2.
    """
    n = allocation.shape[1]
    a_eff, p3, yaw_dir = pseudo_inverses(allocation, health)
    thrust_dir = p3[:, 0]
    roll_pitch = p3[:, 1:3] @ wrench[1:3]
    # Stage A: rotor i fits when lo_i <= s r_i + T t_i <= hi_i. In thrust units
    # (divide by t_i > 0) a pair (i, j) allows s (a_i - a_j) <= hi'_j - lo'_i.
    t_max = ca.mmax(thrust_dir)
    active = ca.logic_and(health > 0.01, thrust_dir > 1e-6 * t_max)
    t_safe = ca.if_else(active, thrust_dir, 1.0)
    big = 1e12
    a = ca.if_else(active, roll_pitch / t_safe, 0.0)
    lo = ca.if_else(active, lower / t_safe, -big)
    hi = ca.if_else(active, upper / t_safe, big)
    diff = ca.repmat(a, 1, n) - ca.repmat(a.T, n, 1)  # a_i - a_j
    room = ca.repmat(hi.T, n, 1) - ca.repmat(lo, 1, n)  # hi'_j - lo'_i
    pos = diff > _TINY
    ratio = ca.if_else(pos, room / ca.if_else(pos, diff, 1.0), 1.0)
    s_rp = ca.fmax(ca.fmin(ca.mmin(ratio), 1.0), 0.0)
    t_low = ca.mmax(lo - s_rp * a)
    t_high = ca.mmin(hi - s_rp * a)
    thrust = ca.fmin(ca.fmax(wrench[0], t_low), t_high)
    base = s_rp * roll_pitch + thrust * thrust_dir
    # Stage B: the missing yaw moment along the pure-yaw direction, scaled to fit.
    missing = wrench[3] - a_eff[3, :] @ base
    step = yaw_dir * missing
    up = step > _TINY
    down = step < -_TINY
    safe = ca.if_else(ca.logic_or(up, down), step, 1.0)
    limit = ca.if_else(up, (upper - base) / safe, ca.if_else(down, (lower - base) / safe, 1.0))
    s_yaw = ca.fmax(ca.fmin(ca.mmin(limit), 1.0), 0.0)
    squared = ca.fmin(ca.fmax(base + s_yaw * step, lower), upper)
    return MixerOutput(
        squared=squared,
        wrench=a_eff @ squared,
        roll_pitch_scale=s_rp,
        thrust=thrust,
        yaw_scale=s_yaw,
    )
