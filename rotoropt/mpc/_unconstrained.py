r"""The linear MPC's QP solved without constraints first, with a check of every row.

The condensed QP (:class:`~rotoropt.mpc.CondensedQp`) is ``min 1/2 S^T H S + g^T S +
rho_2/2 |sigma|^2 + rho_1 1^T sigma`` over the commands ``S`` and the slacks ``sigma >= 0``,
subject to the soft rows ``|soft S + f_c| <= 1 + sigma`` (relative to their limits), the
voltage rows ``v_low <= volt S + f_v <= v_high`` and the box. Its unconstrained minimiser with
``sigma = 0``, ``S* = -H^{-1} g``, is the QP's exact answer whenever it meets every row:
the KKT conditions then hold with all row multipliers zero and the multiplier of
``sigma >= 0`` equal to ``rho_1 >= 0``. With the hover linearisation ``g = G z`` is linear
in the step's vector ``z = [x0, d, x_ref, s_ref]``, so the plan and every row value are
two matrix products, ``S* = K z`` and ``[soft; volt] S* + f``, checked against fixed
bounds. Only when a row would be violated does the MPC call the QP solver (OSQP).

On smooth references (the Crazyflie circle: no row active) a step is then one compiled
CasADi call for ``z`` and one BLAS product. Nothing is approximate: the shortcut is taken
only when it is the QP's answer, to rounding.
"""

from __future__ import annotations

import functools

import numpy as np
import scipy.linalg

from rotoropt.mpc._qp import QpAnswer

__all__ = ["RowCheck", "check_rows", "exact_answer", "no_slack"]


class RowCheck:
    """The unconstrained answer of the condensed QP and the check of its rows.

    Parameters
    ----------
    hessian : (nN, nN) array
        Hessian in the commands ``S`` (positive definite).
    gradient : (nN, m) array
        ``g = gradient @ z_used`` (the entries of ``z`` the gradient uses).
    rows : (n_r, nN) array
        The constrained rows on ``S``: soft rows (relative), then voltage rows.
    free : (n_r, m_f) array
        Their parts that do not depend on ``S``: ``row values = rows @ S + free @ z_free``
        (``z_free = [x0, d]``).
    """

    def __init__(self, hessian, gradient, rows, free) -> None:
        factor = scipy.linalg.cho_factor(hessian)
        # Two products, the plan and then the rows, move 2.5x fewer matrix bytes than one
        # product with the rows' gain folded in: 11 against 17-20 us on the Crazyflie
        # (300 x 422), the same run.
        self.gain = np.ascontiguousarray(-scipy.linalg.cho_solve(factor, gradient))
        self.rows = np.ascontiguousarray(rows)
        self.free = np.ascontiguousarray(free)
        self.n_u = hessian.shape[0]
        self.low = np.full(self.n_u + len(rows), -np.inf)
        self.high = np.full(self.n_u + len(rows), np.inf)

    def set_bounds(self, box_low, box_high, row_low, row_high) -> None:
        """Bounds of the plan (nN,) and of the rows (n_r,) (``-inf``/``inf``: released)."""
        self.low[:] = np.concatenate([box_low, row_low])
        self.high[:] = np.concatenate([box_high, row_high])

    def solve(self, z_used: np.ndarray, z_free: np.ndarray) -> np.ndarray | None:
        """The plan ``S`` (nN,) when it meets every bound, else ``None``."""
        plan = self.gain @ z_used
        values = np.concatenate([plan, self.rows @ plan + self.free @ z_free])
        if (values >= self.low).all() and (values <= self.high).all():
            return plan
        return None


def check_rows(plan, rows, free, low, high) -> bool:
    """Whether ``plan`` (nN,) meets ``low <= rows @ plan + free <= high`` and its box
    (the first nN entries of ``low``/``high``): the time-varying form of
    :meth:`RowCheck.solve`, for matrices that change every step."""
    values = np.concatenate([plan, rows @ plan + free])
    return bool((values >= low).all() and (values <= high).all())


@functools.cache
def no_slack(horizon: int) -> np.ndarray:
    """The zero slacks (N,) of every exact answer of horizon ``horizon``: one read-only
    array, so that a caller can tell an exact answer by identity and skip its slack
    product (``answer.sigma is no_slack(N)``)."""
    zeros = np.zeros(horizon)
    zeros.flags.writeable = False
    return zeros


def exact_answer(plan: np.ndarray) -> QpAnswer:
    """The :class:`~rotoropt.mpc.QpAnswer` of an unconstrained ``plan`` (N, n) that meets
    every row: solved exactly, no iterations, zero slacks (:func:`no_slack`)."""
    return QpAnswer(
        plan=plan,
        sigma=no_slack(len(plan)),
        status="solved",  # exactly: the unconstrained answer meets every row
        capped=False,
        time_limited=False,
        iterations=0,
        residual=0.0,
    )
