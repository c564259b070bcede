"""Minimum-snap trajectories through waypoints, solved as a QP with OSQP.

Each axis is a piecewise polynomial of degree 7 in the normalised segment time
``tau = (t - t_j) / T_j``; the cost is the snap energy
``sum_axes integral (d^4 p / dt^4)^2 dt``. Constraints (all equalities):

- each segment starts and ends at its waypoints;
- velocity, acceleration and jerk are zero at the first and last waypoint;
- derivatives 1 to 4 are continuous at interior waypoints.

The optimum is then also continuous in derivatives 5 and 6 (the natural conditions
of the variational problem: a minimum-snap spline is C^6 at its knots), which the
tests check as evidence that the QP was solved, not just satisfied.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from math import factorial

import numpy as np
import osqp
import scipy.sparse as sp

from rotoropt._util.checks import angle, number
from rotoropt._util.checks import times as _times
from rotoropt.errors import TrajectoryError
from rotoropt.physics._frames import wrap_angle
from rotoropt.references._curves import ReferenceSamples

__all__ = ["MinSnap", "min_snap"]

DEGREE = 7
_N_COEFF = DEGREE + 1
_BOUNDARY_ORDERS = (1, 2, 3)  # zero at the first and last waypoint
_CONTINUITY_ORDERS = (1, 2, 3, 4)  # continuous at interior waypoints
# The constraint residual a solved QP must reach, relative to the waypoint scale; polishing
# solves the KKT system of the (all active) equalities, so it lands at rounding level.
_RESIDUAL_TOLERANCE = 1e-7


def _basis(order: int, tau: np.ndarray) -> np.ndarray:
    """d^order/dtau^order of tau^i, i = 0..7, at each tau: shape (len(tau), 8)."""
    tau = np.asarray(tau, dtype=float).reshape(-1, 1)
    powers = np.arange(_N_COEFF)
    scale = np.array([factorial(i) / factorial(i - order) if i >= order else 0.0 for i in powers])
    exponent = np.clip(powers - order, 0, None)
    return scale * tau**exponent


def _snap_hessian() -> np.ndarray:
    """H with c^T H c = integral_0^1 (d^4/dtau^4 sum c_i tau^i)^2 dtau."""
    hessian = np.zeros((_N_COEFF, _N_COEFF))
    for i in range(4, _N_COEFF):
        for j in range(4, _N_COEFF):
            falling_i = factorial(i) / factorial(i - 4)
            falling_j = factorial(j) / factorial(j - 4)
            hessian[i, j] = falling_i * falling_j / (i + j - 7)
    return hessian


def _qp_matrices(points: np.ndarray, durations: np.ndarray):
    """Cost Hessian P, equality matrix A and right-hand side b of one axis.

    The unknowns are the normalised coefficients, segment by segment. P is scaled
    by ``T_ref^7`` and each continuity row of order k by ``min(T_j, T_j+1)^k`` (the
    solution does not change; the numbers stay near 1).
    """
    m = len(durations)
    t_ref = float(np.mean(durations))
    hessian = _snap_hessian()
    blocks = [hessian * (t_ref / duration) ** 7 for duration in durations]
    cost = sp.block_diag(blocks, format="csc")
    rows, rhs = [], []

    def row(entries):
        line = np.zeros(m * _N_COEFF)
        for segment, values in entries:
            line[segment * _N_COEFF : (segment + 1) * _N_COEFF] += values
        return line

    start, end = _basis(0, [0.0])[0], _basis(0, [1.0])[0]
    for j in range(m):
        rows += [row([(j, start)]), row([(j, end)])]
        rhs += [points[j], points[j + 1]]
    for k in _BOUNDARY_ORDERS:
        rows.append(row([(0, _basis(k, [0.0])[0])]))
        rows.append(row([(m - 1, _basis(k, [1.0])[0])]))
        rhs += [0.0, 0.0]
    for j in range(m - 1):
        left, right = durations[j], durations[j + 1]
        shortest = min(left, right)
        for k in _CONTINUITY_ORDERS:
            rows.append(
                row(
                    [
                        (j, _basis(k, [1.0])[0] * (shortest / left) ** k),
                        (j + 1, -_basis(k, [0.0])[0] * (shortest / right) ** k),
                    ]
                )
            )
            rhs.append(0.0)
    return cost, sp.csc_matrix(np.array(rows)), np.array(rhs, dtype=float)


def _solve(points: np.ndarray, durations: np.ndarray) -> np.ndarray:
    """Normalised coefficients (3, M, 8): one OSQP solve for the three axes together."""
    m = len(durations)
    per_axis = [_qp_matrices(points[:, axis], durations) for axis in range(3)]
    cost = sp.block_diag([p for p, _, _ in per_axis], format="csc")
    constraints = sp.block_diag([a for _, a, _ in per_axis], format="csc")
    rhs = np.concatenate([b for _, _, b in per_axis])
    legacy = osqp.__version__.startswith("0.")  # osqp 0.6 names; 1.x renamed them
    solver = osqp.OSQP()
    solver.setup(
        cost,
        np.zeros(cost.shape[0]),
        constraints,
        rhs,
        rhs,
        verbose=False,
        eps_abs=1e-10,
        eps_rel=1e-10,
        max_iter=200_000,
        **{"polish" if legacy else "polishing": True},
    )
    result = solver.solve() if legacy else solver.solve(raise_error=False)
    solved = osqp.constant("OSQP_SOLVED") if legacy else osqp.SolverStatus.OSQP_SOLVED
    if result.info.status_val != solved:
        raise TrajectoryError(
            f"OSQP could not solve the minimum-snap QP: status {result.info.status!r} "
            f"after {result.info.iter} iterations ({m} segments)"
        )
    x = np.asarray(result.x, dtype=float)
    scale = max(1.0, float(np.max(np.abs(points))))
    residual = float(np.max(np.abs(constraints @ x - rhs)))
    if not np.isfinite(residual) or residual > _RESIDUAL_TOLERANCE * scale:
        raise TrajectoryError(
            f"the minimum-snap QP solution misses its constraints by {residual:.3g} m "
            f"(tolerance {_RESIDUAL_TOLERANCE * scale:.3g} m); try less extreme segment times"
        )
    return x.reshape(3, m, _N_COEFF)


@dataclass(frozen=True, eq=False)
class MinSnap:
    """A minimum-snap trajectory (see :func:`min_snap`); holds its ends outside ``times``."""

    points: tuple[tuple[float, float, float], ...]
    times: tuple[float, ...]
    coefficients: np.ndarray = field(repr=False)
    """(3, M, 8) polynomial coefficients of each axis and segment, in ``tau`` in [0, 1]."""
    yaw: float
    name: str = field(default="min_snap", init=False)
    step_from: None = field(default=None, init=False)
    step_to: None = field(default=None, init=False)

    def derivative(self, time, order: int) -> np.ndarray:
        """The ``order``-th time derivative of the position at ``time`` (N,) s: (N, 3).

        Outside ``[times[0], times[-1]]`` the first or last point is held (derivatives
        zero). At a waypoint the segment that starts there is used.
        """
        if int(order) != order or order < 0:
            raise ValueError(f"order must be an integer >= 0, got {order!r}")
        t = _times(time)
        knots = np.asarray(self.times)
        durations = np.diff(knots)
        j = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, len(durations) - 1)
        tau = np.clip((t - knots[j]) / durations[j], 0.0, 1.0)
        basis = _basis(order, tau) / durations[j, None] ** order
        values = np.einsum("nc,anc->na", basis, self.coefficients[:, j, :])
        outside = (t < knots[0]) | (t > knots[-1])
        if order > 0:
            values[outside] = 0.0
        return values

    def sample(self, time: np.ndarray) -> ReferenceSamples:
        """Sample at ``time`` (N,) s (fixed yaw)."""
        t = _times(time)
        return ReferenceSamples(
            t,
            self.derivative(t, 0),
            self.derivative(t, 1),
            self.derivative(t, 2),
            np.full(len(t), float(wrap_angle(np.float64(self.yaw)))),
            np.zeros(len(t)),
        )

    def snap_cost(self) -> float:
        """``sum_axes integral (d^4 p / dt^4)^2 dt`` over the whole trajectory (m^2 / s^7)."""
        return snap_cost(self.coefficients, np.diff(self.times))


def snap_cost(coefficients: np.ndarray, durations: np.ndarray) -> float:
    """Snap energy of normalised coefficients (3, M, 8) with segment durations (M,) s."""
    hessian = _snap_hessian()
    return float(
        sum(
            c @ hessian @ c / durations[j] ** 7 for axis in coefficients for j, c in enumerate(axis)
        )
    )


def min_snap(points, times, *, yaw: float = 0.0) -> MinSnap:
    """The minimum-snap trajectory through ``points`` reached at ``times``.

    Parameters
    ----------
    points : (K, 3) array_like, NED m, K >= 2
        Waypoints, passed through exactly.
    times : (K,) array_like, s
        Strictly increasing times at which each waypoint is reached.
    yaw : float, rad
        Fixed heading, within a full turn (a larger value is refused: it is almost
        always degrees).

    Returns
    -------
    MinSnap
        A reference (``sample(time)``) that starts and ends at rest (velocity,
        acceleration and jerk zero) and holds the end points outside ``times``.

    Raises
    ------
    ValueError
        Bad shapes, non-finite values or times that do not increase.
    TrajectoryError
        OSQP did not solve the QP.
    """
    array = np.asarray(points, dtype=float)
    if array.ndim != 2 or array.shape[1] != 3 or len(array) < 2:
        raise ValueError(f"points must have shape (K, 3) with K >= 2, got shape {array.shape}")
    knots = np.asarray(times, dtype=float)
    if knots.shape != (len(array),):
        raise ValueError(f"times must have shape ({len(array)},), got shape {knots.shape}")
    if not (np.all(np.isfinite(array)) and np.all(np.isfinite(knots))):
        raise ValueError("points and times must be finite")
    if np.any(np.diff(knots) <= 0):
        raise ValueError(f"times must be strictly increasing, got {knots.tolist()}")
    yaw = angle(number(yaw, "yaw"), "yaw")
    coefficients = _solve(array, np.diff(knots))
    return MinSnap(
        tuple(tuple(float(v) for v in row) for row in array),
        tuple(float(v) for v in knots),
        coefficients,
        number(yaw, "yaw"),
    )
