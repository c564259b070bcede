"""What the MPCs take from their hover model besides the dynamics: the stage and terminal
weights, the checked input box and the measured rotor states (the hover model is the
controllers' ``hover`` attribute).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from rotoropt.model import N_BODY_STATES, ROTOR_SPEEDS

__all__ = ["input_box", "measured_rotor_states", "stage_weights", "terminal_weight"]


def stage_weights(hover, config) -> tuple[np.ndarray, np.ndarray]:
    """``(Q, R)``: ``config``'s state weight (nx, nx), none on the rotor states, and its
    input weight (n, n) for ``hover``'s state and inputs."""
    extra = hover.n_states - N_BODY_STATES
    q = scipy.linalg.block_diag(config.weights.state_matrix(), np.zeros((extra, extra)))
    return q, config.weights.input * np.eye(hover.n_inputs)


def terminal_weight(hover, config) -> np.ndarray:
    """The Riccati matrix (nx, nx) of the infinite-horizon LQR on ``hover``'s discrete model
    with ``config``'s stage weights (:func:`stage_weights`): the MPCs' terminal weight."""
    return scipy.linalg.solve_discrete_are(hover.a, hover.b, *stage_weights(hover, config))


def input_box(hover, omega_min: float) -> tuple[np.ndarray, np.ndarray]:
    """The box (n,) on the relative inputs ``s`` from ``[omega_min, omega_max]``.

    Raises
    ------
    ValueError
        When the hover rotor speeds lie outside it (no input holds the hover).
    """
    low, high = hover.input_bounds(omega_min)
    if np.any(low > 0) or np.any(high < 0):
        model = hover.model
        raise ValueError(
            f"{model.vehicle.name}: hover rotor speeds {hover.omega_hover} lie outside "
            f"[omega_min, omega_max] = [{omega_min}, {model.omega_max}] rad/s"
        )
    return low, high


def measured_rotor_states(hover, state: np.ndarray, previous: np.ndarray, low, high):
    """Initial rotor states ``s`` (n,) in the box ``[low, high]``: from the rotor speeds of
    a (12 + n,) ``state``, else ``previous`` (the last command: exact for ideal actuators)."""
    n = hover.n_inputs
    measured = len(state) >= N_BODY_STATES + n
    s = (state[ROTOR_SPEEDS][:n] / hover.omega_hover) ** 2 - 1.0 if measured else previous
    # minimum/maximum: the same as np.clip at a third of its call overhead per step.
    return np.minimum(np.maximum(s, low), high)
