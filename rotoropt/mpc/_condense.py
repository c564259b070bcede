"""Condensing: the states of a linear prediction as a function of the inputs."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["condense", "sparsify"]


def condense(a: np.ndarray, b: np.ndarray, e: np.ndarray, horizon: int):
    """``X = Phi x_0 + Gamma S + Psi d`` for ``x_{k+1} = A x_k + B s_k + E d``.

    Parameters
    ----------
    a, b, e : (nx, nx), (nx, n), (nx, n_d) arrays
    horizon : int
        ``N``; ``X = (x_1..x_N)`` and ``S = (s_0..s_{N-1})`` stacked.

    Returns
    -------
    phi : (nx N, nx); gamma : (nx N, n N), lower block-triangular; psi : (nx N, n_d)
    """
    nx, n = b.shape
    powers = [np.eye(nx)]
    for _ in range(horizon):
        powers.append(a @ powers[-1])
    phi = np.vstack(powers[1:])
    gamma = np.zeros((nx * horizon, n * horizon))
    psi = np.zeros((nx * horizon, e.shape[1]))
    for k in range(1, horizon + 1):
        for j in range(k):
            gamma[nx * (k - 1) : nx * k, n * j : n * (j + 1)] = powers[k - 1 - j] @ b
        psi[nx * (k - 1) : nx * k] = sum(powers[i] for i in range(k)) @ e
    return phi, gamma, psi


def sparsify(matrix: np.ndarray, tolerance: float, *, rows: bool = True) -> sp.csc_matrix:
    """``matrix`` as CSC without the entries below ``tolerance`` times the largest of
    their row (``rows``) or of the whole matrix."""
    matrix = np.asarray(matrix, dtype=float)
    magnitude = np.abs(matrix)
    if rows:
        scale = magnitude.max(axis=1, keepdims=True) if matrix.size else magnitude
    else:
        scale = magnitude.max() if matrix.size else 0.0
    return sp.csc_matrix(np.where(magnitude > tolerance * scale, matrix, 0.0))
