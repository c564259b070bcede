"""Rotor health in the MPCs: a failed rotor is the healthy model with its input pinned.

Thrust and torque are linear in ``Omega^2 = Omega_h^2 (1 + s)``, so a rotor that gives no
thrust is the healthy prediction model with its input ``s`` pinned at the lower end of the
box (``omega_min``, 0 by default). Nothing is rebuilt or recompiled; a health change
moves only bounds and the reference Function's parameters:

- the failed rotor's input box collapses to its lower end, and its voltage rows are
  released (the speed loop's voltage no longer matters for it);
- the hover references (attitude and inputs that follow the reference acceleration)
  are solved over the healthy rotors with the pinned one's contribution subtracted. On
  a PNPNPN hexacopter the only balanced answer also stops the opposite rotor, which the
  solution finds by itself;
- where yaw authority is gone (:attr:`HealthPlan.yaw_authority`) the yaw error leaves
  the cost, so that the MPC does not trade position for a heading it cannot hold.

A rotor counts as failed below :data:`FAILED_BELOW` effectiveness, the PID mixer's
threshold. Partial effectiveness above it is left to the disturbance estimate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rotoropt.model import PHI, THETA

__all__ = ["FAILED_BELOW", "HealthPlan", "health_plan"]

FAILED_BELOW = 0.01
"""Effectiveness at or below which a rotor is treated as failed (as the PID's mixer)."""
_AT_LIMIT = 0.05


@dataclass(frozen=True, eq=False)
class HealthPlan:
    """What the MPC does for one rotor-health vector."""

    failed: np.ndarray
    """(n,) bool: the rotors treated as failed."""
    low: np.ndarray
    """(n,) lower input bounds."""
    high: np.ndarray
    """(n,) upper input bounds (the lower bound for a failed rotor)."""
    feedforward: np.ndarray
    """(2 + n, 6) maps the wanted accelerations, less :attr:`offset`, to roll, pitch and
    the healthy rotors' inputs (zero rows for the failed ones)."""
    offset: np.ndarray
    """(6,) accelerations the pinned inputs give on the continuous hover model."""
    pinned: np.ndarray
    """(n,) the failed rotors' pinned inputs, 0 for the healthy ones."""
    yaw_authority: bool
    """The healthy rotors can still turn the vehicle both ways about its yaw axis while
    holding thrust, roll and pitch. Not so when the allocation loses rank, or when the
    balanced hover puts a healthy rotor at the bottom of its box (a PNPNPN hexacopter
    with one rotor failed: its opposite rotor stops, and only one yaw direction remains).
    The MPCs then drop the yaw error from their cost, as the PID's allocation drops yaw
    first."""


def health_plan(hover, health, box: tuple[np.ndarray, np.ndarray]) -> HealthPlan:
    """The :class:`HealthPlan` of ``health`` (n,) (1 healthy, 0 failed) for a
    hover model ``hover`` (``LinearMpc.hover``) and its input ``box``."""
    from rotoropt.mpc._config import DISTURBANCE_ROWS

    n = hover.n_inputs
    health = np.asarray(health, dtype=float).ravel()
    if health.shape != (n,) or not np.all(np.isfinite(health)):
        raise ValueError(f"rotor health must be {n} finite numbers, got {health.tolist()}")
    failed = health <= FAILED_BELOW
    if failed.all():
        raise ValueError("every rotor has failed: no MPC can fly this vehicle")
    low, high = (np.asarray(b, dtype=float).copy() for b in box)
    pinned = np.where(failed, low, 0.0)
    high = np.where(failed, low, high)
    rows = list(DISTURBANCE_ROWS)
    b = hover.b_cont[rows]
    healthy = np.flatnonzero(~failed)
    solution = np.linalg.pinv(np.hstack([hover.a_cont[rows][:, [PHI, THETA]], b[:, healthy]]))
    feedforward = np.zeros((2 + n, 6))
    feedforward[:2] = solution[:2]
    feedforward[2 + healthy] = solution[2:]
    # Vertical, roll, pitch and yaw accelerations from the healthy rotors' inputs.
    full_rank = np.linalg.matrix_rank(b[2:][:, healthy]) == 4
    hover_inputs = feedforward[2:] @ -(b @ pinned) + pinned
    room = hover_inputs[healthy] - low[healthy]
    # A healthy rotor within 5 % of the hover speed-squared of its lower limit is at it.
    authority = full_rank and bool(np.all(room > _AT_LIMIT))
    return HealthPlan(
        failed=failed,
        low=low,
        high=high,
        feedforward=feedforward,
        offset=b @ pinned,
        pinned=pinned,
        yaw_authority=authority,
    )
