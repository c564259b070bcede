"""Modes and controllability of a linear model (from :func:`rotoropt.linearize`).

Modes: each eigenvalue with its natural frequency, damping ratio, time constant
and the states its eigenvector moves. Controllability: the Kalman rank and a
margin, the smallest singular value of a normalised controllability matrix.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg

__all__ = [
    "Controllability",
    "Mode",
    "controllability",
    "modes",
    "motor_time_constants",
]

# Eigenvalues closer to zero than this (relative to |A|) are integrators: the rigid body's
# position and yaw are exact zeros of A, and LAPACK returns them at ~1e-16 |A|.
_ZERO = 1e-10


@dataclass(frozen=True)
class Mode:
    """One mode (a real eigenvalue or one of a complex-conjugate pair)."""

    eigenvalue: complex
    """Continuous-time eigenvalue (1/s); for a discrete model ``log(z) / dt``."""
    natural_frequency: float
    """``|lambda|`` (rad/s)."""
    damping: float
    """``-Re(lambda) / |lambda|``; 0 for an integrator (``lambda = 0``), negative when unstable."""
    time_constant: float
    """``-1 / Re(lambda)`` (s): the e-folding time; ``inf`` when ``Re = 0``, negative when
    the mode grows."""
    participation: tuple[tuple[str, float], ...]
    """States the eigenvector moves, largest first: ``(name, |v_k| / max |v|)`` above 0.1.
    For the repeated zero eigenvalue (:attr:`multiplicity` > 1) the states its whole
    invariant subspace moves (row norms of an orthonormal basis): single eigenvectors of
    a repeated eigenvalue are not unique, and numpy's are near-parallel in a Jordan block."""
    multiplicity: int = 1
    """How many eigenvalues this mode stands for: the integrators (``lambda = 0``) are
    one mode with their algebraic multiplicity; every other eigenvalue has its own."""

    @property
    def dominant(self) -> str:
        """Name of the state the mode moves most."""
        return self.participation[0][0]

    @property
    def stable(self) -> bool:
        return self.eigenvalue.real < 0

    @property
    def oscillatory(self) -> bool:
        return self.eigenvalue.imag != 0

    def to_dict(self) -> dict:
        return {
            "eigenvalue": [self.eigenvalue.real, self.eigenvalue.imag],
            "natural_frequency": self.natural_frequency,
            "damping": self.damping,
            "time_constant": None if math.isinf(self.time_constant) else self.time_constant,
            "participation": [list(p) for p in self.participation],
            "multiplicity": self.multiplicity,
        }


def _continuous_eigen(system: control.StateSpace):
    a = np.asarray(system.A, dtype=float)
    values, vectors = np.linalg.eig(a)
    scale = max(1.0, float(np.linalg.norm(a, 2)))
    if system.isdtime(strict=True):
        if np.any(np.abs(values) == 0):
            raise ValueError("the discrete model has an eigenvalue z = 0; no continuous equivalent")
        values = np.log(values.astype(complex)) / system.dt
    values = np.where(np.abs(values) < _ZERO * scale, 0.0, values)
    # Imaginary parts of real eigenvalues come out of eig at rounding level; drop them.
    values = np.where(np.abs(values.imag) < _ZERO * scale, values.real, values)
    return values, vectors


def modes(system: control.StateSpace, *, threshold: float = 0.1) -> tuple[Mode, ...]:
    """The modes of a linear model, slowest first.

    Parameters
    ----------
    system : control.StateSpace
        Continuous or discrete; a discrete model's eigenvalues are mapped to
        continuous time by ``log(z) / dt``.
    threshold : float
        Smallest normalised eigenvector magnitude for a state to be listed as moved.

    Returns
    -------
    tuple of Mode
        One per nonzero real eigenvalue, one per complex pair (the one with ``Im > 0``),
        and one for all the zero eigenvalues together (its :attr:`Mode.multiplicity`),
        sorted by natural frequency.
    """
    values, vectors = _continuous_eigen(system)
    names = system.state_labels
    result = []
    zeros = int(np.sum(values == 0))
    if zeros:
        magnitude = _zero_subspace_rows(system, zeros)
        order = np.argsort(-magnitude, kind="stable")
        participation = tuple(
            (names[i], float(magnitude[i])) for i in order if magnitude[i] >= threshold
        )
        result.append(Mode(0j, 0.0, 0.0, math.inf, participation, multiplicity=zeros))
    for k, value in enumerate(values):
        value = complex(value)
        if value.imag < 0 or value == 0:
            continue
        magnitude = np.abs(vectors[:, k])
        magnitude = magnitude / magnitude.max()
        order = np.argsort(-magnitude, kind="stable")
        participation = tuple(
            (names[i], float(magnitude[i])) for i in order if magnitude[i] >= threshold
        )
        size = abs(value)
        result.append(
            Mode(
                eigenvalue=value,
                natural_frequency=size,
                damping=0.0 if size == 0 else -value.real / size,
                time_constant=math.inf if value.real == 0 else -1.0 / value.real,
                participation=participation,
            )
        )
    return tuple(sorted(result, key=lambda m: (m.natural_frequency, m.dominant)))


def _zero_subspace_rows(system: control.StateSpace, count: int) -> np.ndarray:
    """Row norms (normalised to 1) of an orthonormal basis of the invariant subspace of
    the ``count`` eigenvalues nearest zero (continuous) or one (discrete): ordered real
    Schur form, whose leading ``count`` Schur vectors span it."""
    a = np.asarray(system.A, dtype=float)
    centre = 1.0 if system.isdtime(strict=True) else 0.0
    distance = np.sort(np.abs(np.linalg.eigvals(a) - centre))
    cut = (
        distance[count - 1]
        if count == len(distance)
        else 0.5 * sum(distance[count - 1 : count + 1])
    )
    _, basis, found = scipy.linalg.schur(
        a, output="real", sort=lambda re, im: abs(complex(re, im) - centre) <= cut
    )
    rows = np.linalg.norm(basis[:, :found], axis=1)
    return rows / rows.max()


def motor_time_constants(system: control.StateSpace) -> np.ndarray:
    """Time constants (s) of the rotor-speed states ``Omega_i`` of a model with motors.

    ``tau_i = -1 / (d Omega_dot_i / d Omega_i)`` at the trim, from a continuous model
    linearised with ``inputs="voltage"``.
    """
    if system.isdtime(strict=True):
        raise ValueError("motor_time_constants needs the continuous model (discrete_dt=None)")
    names = system.state_labels
    rows = [k for k, name in enumerate(names) if name.startswith("Omega_")]
    if not rows:
        raise ValueError(
            f"the model has no rotor-speed states (states {names}); linearise with inputs='voltage'"
        )
    a = np.asarray(system.A, dtype=float)
    return np.array([-1.0 / a[k, k] for k in rows])


@dataclass(frozen=True)
class Controllability:
    """Result of :func:`controllability`."""

    rank: int
    """Numerical rank of the controllability matrix."""
    n_states: int
    margin: float
    """Smallest over largest singular value of the scaled controllability matrix, in [0, 1];
    0 means uncontrollable, small means some direction needs large inputs."""
    singular_values: np.ndarray
    """All singular values of the scaled matrix, largest first (n_states,)."""
    weakest: tuple[tuple[str, float], ...]
    """The least controllable state direction: ``(name, |component|)`` above 0.1, largest first."""

    @property
    def controllable(self) -> bool:
        return self.rank == self.n_states


def controllability(system: control.StateSpace) -> Controllability:
    """Kalman rank test with a normalised margin.

    The controllability matrix ``K = [B', A'B', ..., A'^(n-1) B']`` is formed with time
    scaled so that ``|A'|_2 = 1`` and each input column of ``B'`` of unit norm; each
    state row of ``K`` is then scaled to unit norm (a diagonal state scaling, which
    changes no rank). The margin is the ratio of its smallest to its largest singular
    value: independent of the units of the inputs, 0 when uncontrollable, small when
    some state direction needs large or long inputs.

    Parameters
    ----------
    system : control.StateSpace
        Continuous or discrete.
    """
    a = np.asarray(system.A, dtype=float)
    b = np.asarray(system.B, dtype=float)
    n = a.shape[0]
    a_norm = float(np.linalg.norm(a, 2))
    a_scaled = a / a_norm if a_norm > 0 else a
    column_norms = np.linalg.norm(b, axis=0)
    b_scaled = b[:, column_norms > 0] / column_norms[column_norms > 0]
    if b_scaled.shape[1] == 0:
        return Controllability(0, n, 0.0, np.zeros(n), ((system.state_labels[0], 1.0),))
    blocks = [b_scaled]
    for _ in range(n - 1):
        blocks.append(a_scaled @ blocks[-1])
    matrix = np.hstack(blocks)
    row_norms = np.linalg.norm(matrix, axis=1)
    matrix = matrix / np.where(row_norms > 0, row_norms, 1.0)[:, None]
    u, s, _ = np.linalg.svd(matrix)
    s = np.concatenate([s, np.zeros(max(0, n - s.size))])[:n]
    tolerance = max(matrix.shape) * np.finfo(float).eps * s[0]
    rank = int(np.sum(s > tolerance))
    weakest_vector = np.abs(u[:, n - 1])
    weakest_vector = weakest_vector / weakest_vector.max()
    order = np.argsort(-weakest_vector, kind="stable")
    weakest = tuple(
        (system.state_labels[i], float(weakest_vector[i]))
        for i in order
        if weakest_vector[i] >= 0.1
    )
    return Controllability(
        rank=rank,
        n_states=n,
        margin=float(s[-1] / s[0]) if s[0] > 0 else 0.0,
        singular_values=s,
        weakest=weakest,
    )
