"""Control allocation: from a wanted wrench ``[T_total, M_x, M_y, M_z]`` to rotor speeds.

``D = A @ Omega^2`` (CONVENTIONS.md, "Allocation"). For four rotors ``A`` is
square and inverted exactly; for more, or when the speeds would leave
``[Omega_min, Omega_max]``, the allocation is a bounded least-squares problem.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rotoropt.errors import AllocationError
from rotoropt.model._model import Model
from rotoropt.model._resolve import as_model

__all__ = ["Allocation", "allocate", "allocation_inverse", "hover_rotor_speeds"]


@dataclass(frozen=True)
class Allocation:
    """Result of :func:`allocate`."""

    omega: np.ndarray
    """Rotor speeds (n,), rad/s."""
    wrench: np.ndarray
    """Wrench the rotor speeds give (4,): ``[T_total (N), M_x, M_y, M_z (N m)]``."""
    requested: np.ndarray
    """Wrench that was asked for (4,)."""
    at_lower: np.ndarray
    """Which rotors sit at ``omega_min`` (n,) bool."""
    at_upper: np.ndarray
    """Which rotors sit at ``omega_max`` (n,) bool."""

    @property
    def error(self) -> np.ndarray:
        """``requested - wrench`` (4,)."""
        return self.requested - self.wrench

    @property
    def saturated(self) -> bool:
        """True when any rotor sits at a limit."""
        return bool(self.at_lower.any() or self.at_upper.any())


def allocation_inverse(model: Model) -> np.ndarray:
    """Exact ``A^-1`` (4, 4) for a four-rotor vehicle: ``Omega^2 = A^-1 @ D``."""
    model = as_model(model, name="model")
    if model.n_rotors != 4:
        raise AllocationError(
            f"{model.vehicle.name} has {model.n_rotors} rotors: A is 4 x {model.n_rotors} and "
            "has no inverse; use allocate() (bounded least squares)"
        )
    return np.linalg.inv(model.allocation)


def allocate(
    model: Model,
    wrench,
    *,
    omega_min: float | np.ndarray = 0.0,
    omega_max: float | np.ndarray | None = None,
    weights=None,
) -> Allocation:
    """Rotor speeds that best give ``wrench`` within the speed limits.

    Minimises ``|W (A Omega^2 - D)|`` subject to ``omega_min^2 <= Omega^2 <= omega_max^2``.
    When the unconstrained minimum-norm solution ``A^+ D`` is within the limits it
    is returned (exact, and the least ``sum Omega^2`` for ``n > 4``).

    Parameters
    ----------
    model : Model, Vehicle, preset name or vehicle file path
    wrench : (4,) array
        ``[T_total (N, upward positive), M_x, M_y, M_z (N m)]``.
    omega_min, omega_max : float or (n,) array, rad/s
        Speed limits; ``omega_max`` defaults to :attr:`Model.omega_max`.
    weights : (4,) array, optional
        Weight of each wrench component; by default each row of ``A`` is scaled
        to unit norm so that the four axes count alike relative to their authority.
    """
    model = as_model(model, name="model")
    a = model.allocation
    requested = np.asarray(wrench, dtype=float).reshape(4)
    if not np.all(np.isfinite(requested)):
        raise AllocationError(f"wrench {requested.tolist()} is not finite")
    lower, upper = _squared_bounds(model, omega_min, omega_max)
    w = 1 / np.linalg.norm(a, axis=1) if weights is None else np.asarray(weights, dtype=float)
    squared = np.linalg.pinv(a) @ requested
    if np.any(squared < lower) or np.any(squared > upper):
        squared = _bounded_least_squares(a, requested, w, lower, upper)
    omega = np.sqrt(squared)
    span = np.maximum(upper - lower, 1.0)
    return Allocation(
        omega=omega,
        wrench=a @ squared,
        requested=requested,
        at_lower=squared <= lower + 1e-9 * span,
        at_upper=squared >= upper - 1e-9 * span,
    )


def _squared_bounds(model: Model, omega_min, omega_max) -> tuple[np.ndarray, np.ndarray]:
    """The speed limits as (n,) bounds on Omega^2, (rad/s)^2."""
    n = model.n_rotors
    lower = np.broadcast_to(np.asarray(omega_min, dtype=float), (n,)) ** 2
    upper = (
        np.broadcast_to(
            model.omega_max if omega_max is None else np.asarray(omega_max, dtype=float), (n,)
        )
        ** 2
    )
    if np.any(lower > upper):
        raise AllocationError(f"omega_min {np.sqrt(lower)} exceeds omega_max {np.sqrt(upper)}")
    return lower, upper


def _bounded_least_squares(a, requested, w, lower, upper) -> np.ndarray:
    """Omega^2 minimising ``|w (A Omega^2 - D)|`` within ``[lower, upper]``."""
    # Imported here: scipy.optimize is slow to import and only this case needs it.
    from scipy.optimize import lsq_linear

    n = a.shape[1]
    scaled_a, scaled_d = w[:, None] * a, w * requested
    # A tiny pull towards the middle of the box makes the solution unique for n > 4
    # without moving it measurably (1e-9 of the scaled residual).
    reg = 1e-9 * np.linalg.norm(scaled_a)
    middle = (lower + upper) / 2
    stacked_a = np.vstack([scaled_a, reg * np.eye(n)])
    stacked_d = np.concatenate([scaled_d, reg * middle])
    solution = lsq_linear(stacked_a, stacked_d, bounds=(lower, upper), method="bvls")
    return np.clip(solution.x, lower, upper)


def hover_rotor_speeds(model: Model) -> np.ndarray:
    """Rotor speeds (n,) rad/s that balance the weight with no moment, at level attitude.

    The minimum ``sum Omega^2`` solution. Raises :class:`AllocationError` when the
    motors cannot hold it at ``v_max``, giving the numbers.
    """
    model = as_model(model, name="model")
    vehicle = model.vehicle
    squared = np.linalg.pinv(model.allocation) @ np.array([vehicle.weight, 0, 0, 0])
    if np.any(squared <= 0):
        raise AllocationError(
            f"{vehicle.name}: the balanced hover needs negative Omega^2 {squared.tolist()}"
        )
    omega = np.sqrt(squared)
    worst = int(np.argmax(omega / model.omega_max))
    if omega[worst] > model.omega_max[worst]:
        thrust = model.k_thrust[worst] * squared[worst]
        thrust_max = model.k_thrust[worst] * model.omega_max[worst] ** 2
        raise AllocationError(
            f"{vehicle.name} cannot hover: rotor {worst + 1} needs {thrust:.3g} N "
            f"({omega[worst]:.1f} rad/s), the motor gives at most {thrust_max:.3g} N "
            f"({model.omega_max[worst]:.1f} rad/s) at v_max = {model.v_max[worst]:.3g} V"
        )
    return omega
