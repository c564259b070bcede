"""Weighted least squares over the shooting segments, and its Gauss-Newton statistics.

Unknowns: each segment's first node ``s_k`` (nx,) and the scaled parameters
``z = theta / scale``. The cost is ``1/2 sum ((data - Y) / sigma)^2`` over every logged
sample, plus ``1/2 sum ((theta - mean) / std)^2`` for the priors. It is minimised by
Levenberg-Marquardt on the exact Jacobians: the model's step Jacobians (CasADi, compiled
to C when a compiler is present) chained along each segment give ``dY/ds_k`` and
``dY/dz``, and the nodes are eliminated segment by segment (Bock's condensing), so each
iteration solves one (m, m) system. ipopt on the same problem (all sample states as
variables, the steps as constraints) was tried first: its exact Hessian of the
Lagrangian through ``map`` took 12 s to build and 1.3 s per Jacobian for a 10 s log on
this machine, too slow for the 30 s budget of a 60 s log.

Free nodes (no continuity between segments, the default) let an open-loop unstable
airframe in unmeasured wind be fitted: each short segment starts from its own state,
which absorbs the wind's slow drift. ``continuity=True`` makes the whole log one segment.

The statistics linearise at the optimum: the information about ``z`` is
``F = sum_k (G_zz - G_xz^T G_xx^+ G_xz)`` (the nodes projected out, a Schur complement)
plus the priors; ``F^-1`` is the Gauss-Newton covariance, with each signal's ``sigma``
its own residual spread. The reported covariance is the sandwich ``F^-1 B F^-1`` with
``B`` the Newey-West covariance of the segments' reduced scores (:func:`score_covariance`)
plus the priors' information.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rotoropt.physics._rigid_body import N_BODY_STATES

from ._shooting import Shooting
from ._unknowns import Unknowns

__all__ = ["Fit", "information", "initial_nodes", "score_covariance", "solve"]

#: Stop when a step lowers the cost (half the weighted chi-square) by less than this: a
#: cost change of 1e-3 moves the estimate by ~0.05 of its standard error, far below
#: what the data resolve, and the tail of Levenberg-Marquardt to rounding costs tens of
#: iterations for nothing.
COST_TOLERANCE = 1e-3


@dataclass(frozen=True)
class Fit:
    theta: np.ndarray
    nodes: np.ndarray
    """(K, nx) each segment's first state at the optimum."""
    states: np.ndarray
    """(N, nx) the predicted signals."""
    success: bool
    message: str
    iterations: int


def initial_nodes(shooting: Shooting, z0: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """(K, nx) logged signals at each segment start, ``fallback`` (nx,) where not logged;
    unlogged rotor speeds simulated along the log through the motor model at ``z0``."""
    nodes = np.where(shooting.mask > 0, shooting.data, fallback[None, :])
    q0 = shooting.fittable(z0)
    if shooting.chained_speeds:
        x = nodes[0].copy()
        for j in range(shooting.time.size - 1):
            x[:N_BODY_STATES] = nodes[j, :N_BODY_STATES]
            x = np.asarray(shooting.step(x, shooting.inputs[j], q0)).ravel()
            nodes[j + 1, N_BODY_STATES:-3] = x[N_BODY_STATES:-3]
    return nodes[shooting.starts]


def propagate(shooting: Shooting, nodes: np.ndarray, z: np.ndarray, *, sensitivities=True):
    """Predicted signals (N, nx) from the nodes, and with ``sensitivities`` their
    derivatives ``dY/ds`` (N, nx, nx) and ``dY/dz`` (N, nx, m), all segments at once."""
    N, nx = shooting.data.shape
    starts = shooting.starts
    K, m = starts.size, z.size
    function = shooting.batch_jacobian if sensitivities else shooting.batch_step
    x = np.array(nodes, dtype=float)
    sx = np.broadcast_to(np.eye(nx), (K, nx, nx)).copy()
    sz = np.zeros((K, nx, m))
    states = np.zeros((N, nx))
    ds = np.zeros((N, nx, nx)) if sensitivities else None
    dz = np.zeros((N, nx, m)) if sensitivities else None
    for lag in range(shooting.samples):
        index = starts + lag
        valid = index < N
        states[index[valid]] = x[valid]
        if sensitivities:
            ds[index[valid]], dz[index[valid]] = sx[valid], sz[valid]
        if lag == shooting.samples - 1 or not np.any(index + 1 < N):
            break
        steps = np.minimum(index, N - 2)  # segments that ended step on harmlessly
        q, seeds = shooting.fittable(z), shooting.seeds
        arguments = (x.T, shooting.inputs[steps].T, q) + ((seeds,) if sensitivities else ())
        out = function(*arguments)  # views of reused buffers
        x = out[0].T.copy()
        if sensitivities:
            a = np.asarray(out[1]).reshape(nx, K, nx).transpose(1, 0, 2)
            b = np.asarray(out[2]).reshape(nx, K, -1)[:, :, :m].transpose(1, 0, 2)
            sx, sz = a @ sx, a @ sz + b
    return states, ds, dz


def _blocks(shooting: Shooting, weights, residual, ds, dz):
    """Per segment ``G_xx (K,nx,nx), G_xz (K,nx,m), G_zz (m,m) summed, g_x (K,nx), g_z``."""
    K, M = shooting.starts.size, shooting.samples
    N, ny, nx = ds.shape
    m = dz.shape[2]
    pad = K * M - N  # the last segment may be short: zero-weight rows fill it

    def stacked(a, width):
        # (N, ny, width) weighted, as (K, M * ny, width): one batched product per block.
        a = weights[:, :, None] * a
        a = np.concatenate([a, np.zeros((pad, ny, width))]) if pad else a
        return a.reshape(K, M * ny, width)

    jx, jz = stacked(ds, nx), stacked(dz, m)
    r = (weights * residual).ravel()
    r = np.concatenate([r, np.zeros(pad * ny)]).reshape(K, M * ny, 1)
    jxt = jx.transpose(0, 2, 1)
    gxx, gxz, gx = jxt @ jx, jxt @ jz, (jxt @ r)[:, :, 0]
    gz = (jz.transpose(0, 2, 1) @ r)[:, :, 0]
    flat = jz.reshape(-1, m)
    return gxx, gxz, flat.T @ flat, gx, gz


def _cost(weights, residual, z, prior_z, prior_w) -> float:
    return 0.5 * float(np.sum((weights * residual) ** 2) + np.sum((prior_w * (z - prior_z)) ** 2))


def _step(blocks, damping, z, lo, hi):
    """The Levenberg-Marquardt step ``(new z, node steps (K, nx))`` for one damping."""
    gxx, gxz, gzz, gx, gz = blocks
    nx, m = gxx.shape[1], z.size
    # Marquardt's scaling: damp each unknown by its own curvature (plus a floor for node
    # entries the data do not see, e.g. an unlogged position).
    dxx = np.einsum("kii->ki", gxx)
    hxx = gxx + damping * np.einsum("ki,ij->kij", dxx + 1e-12 * dxx.max(), np.eye(nx))
    solve_x = np.linalg.solve(hxx, np.concatenate([gxz, gx[:, :, None]], axis=2))
    hzz = gzz + damping * np.diag(np.diag(gzz) + 1e-12 * np.diag(gzz).max())
    hzz = hzz - np.einsum("kia,kib->ab", gxz, solve_x[:, :, :m])
    rhs = gz - np.einsum("kia,ki->a", gxz, solve_x[:, :, m])
    new_z = np.clip(z + np.linalg.solve(hzz, rhs), lo, hi)
    return new_z, solve_x[:, :, m] - np.einsum("kia,a->ki", solve_x[:, :, :m], new_z - z)


def solve(
    shooting: Shooting,
    unknowns: Unknowns,
    sigma: np.ndarray,
    *,
    prior_mean: np.ndarray,
    prior_std: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    start: tuple[np.ndarray, np.ndarray],
    max_iter: int = 100,
) -> Fit:
    """Levenberg-Marquardt from ``start = (theta, nodes (K, nx))``."""
    scale = unknowns.scale
    theta, nodes = start
    z = theta / scale
    lo, hi = lower / scale, upper / scale
    weights = shooting.mask / sigma[None, :]
    finite = np.isfinite(prior_std)
    prior_w = np.where(finite, scale / np.where(finite, prior_std, 1), 0.0)
    prior_z = prior_mean / scale
    damping, message, success = 1e-5, "iteration limit", False
    states, ds, dz = propagate(shooting, nodes, z)
    cost = _cost(weights, shooting.data - states, z, prior_z, prior_w)
    iteration = 0
    while iteration < max_iter:
        iteration += 1
        gxx, gxz, gzz, gx, gz = _blocks(shooting, weights, shooting.data - states, ds, dz)
        blocks = (gxx, gxz, gzz + np.diag(prior_w**2), gx, gz.sum(0) - prior_w**2 * (z - prior_z))
        while damping < 1e12:
            new_z, step_s = _step(blocks, damping, z, lo, hi)
            trial, *_ = propagate(shooting, nodes + step_s, new_z, sensitivities=False)
            new_cost = _cost(weights, shooting.data - trial, new_z, prior_z, prior_w)
            if np.isfinite(new_cost) and new_cost <= cost:
                break
            damping *= 4.0
        else:
            message, success = "no step lowers the cost (converged to rounding)", True
            break
        decrease = cost - new_cost
        z, nodes, cost = new_z, nodes + step_s, new_cost
        damping = max(damping / 3.0, 1e-9)
        states, ds, dz = propagate(shooting, nodes, z)
        if decrease < COST_TOLERANCE:
            message, success = "converged (cost decrease < 1e-3 of one chi-square unit)", True
            break
    return Fit(z * scale, nodes, states, success, message, iteration)


def information(
    shooting: Shooting,
    unknowns: Unknowns,
    nodes: np.ndarray,
    theta: np.ndarray,
    sigma: np.ndarray,
    prior_std: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The Fisher information (m, m) about ``z = theta / scale`` (nodes eliminated), and
    each segment's reduced score (K, m), in time order.

    The scores make the "meat" of the sandwich covariance ``F^-1 B F^-1``
    (:func:`score_covariance`), which holds when residuals are correlated (turbulence the
    model cannot see); for white residuals ``B`` equals ``F`` on average.
    """
    z = theta / unknowns.scale
    states, ds, dz = propagate(shooting, nodes, z)
    weights = shooting.mask / sigma[None, :]
    gxx, gxz, gzz, gx, gz = _blocks(shooting, weights, shooting.data - states, ds, dz)
    inverse = np.linalg.pinv(gxx, rcond=1e-12, hermitian=True)
    fisher = gzz - np.einsum("kia,kib->ab", gxz, inverse @ gxz)
    scores = gz - np.einsum("kia,ki->ka", gxz, np.einsum("kij,kj->ki", inverse, gx))
    has_prior = np.isfinite(prior_std)
    fisher[has_prior, has_prior] += (unknowns.scale[has_prior] / prior_std[has_prior]) ** 2
    return 0.5 * (fisher + fisher.T), scores


def score_covariance(scores: np.ndarray, lags: int) -> np.ndarray:
    """Newey-West estimate (m, m) of the covariance of the summed segment scores (K, m).

    Each segment's score is a sum over its own samples, so the sum of their outer products
    (``lags = 0``) is right when segments are independent. Turbulence and the
    controller's answer to it correlate neighbouring segments too; the Bartlett-weighted
    cross products up to ``lags`` segments apart add that, and the weights keep the
    estimate positive semi-definite (Newey & West 1987).
    """
    meat = scores.T @ scores
    for lag in range(1, lags + 1):
        cross = scores[lag:].T @ scores[:-lag]
        meat += (1.0 - lag / (lags + 1.0)) * (cross + cross.T)
    return meat
