"""The stage Function of the RTI's Gauss-Newton QP: one stage's Jacobian blocks and vectors.

Stage ``k`` of the multiple-shooting QP (:mod:`rotoropt.mpc._rti`) depends only on
``(x_k, s_k, x_{k+1})``. Its Function gives the dynamics' Jacobians, the defect, the
Gauss-Newton Hessian and gradient of the weighted state error and the soft rows. How they
are formed sets the RTI's cost (``docs/mpc.md``, "Solve times"), so two choices matter:

- the dynamics' Jacobian ``d F / d (x_k, s_k)`` is taken in reverse mode: F has 16 outputs
  (12 with a non-trivial derivative) and 20 inputs, and CasADi's default (forward) mode
  needs 15 % more operations for the lagged-rotor step;
- the Hessian is ``E' M E`` with ``E = d e / d x_{k+1}`` (sparse: the position and
  velocity rows see the attitude, the others one state each) and ``M = W' W`` given per
  stage, instead of ``J' J`` with the dense ``J = W E``: a quarter of the products. Only
  its upper triangle is formed (OSQP reads that, and the Riccati sweep keeps ``P``
  symmetric by construction).

Both are the same numbers up to rounding.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["reverse_jacobian", "stage_function"]


def reverse_jacobian(expression: ca.SX, variable: ca.SX) -> ca.SX:
    """``d expression / d variable`` (SX) by reverse-mode sweeps (one per output row)."""
    rest = [s for s in ca.symvar(expression) if not ca.depends_on(variable, s)]
    others = ca.vertcat(*rest) if rest else ca.SX(0, 1)
    function = ca.Function(
        "reverse_jacobian", [variable, others], [expression], {"ad_weight": 1, "ad_weight_sp": 1}
    )
    return function.jacobian()(variable, others, 0)[0]


def stage_function(step: ca.Function, error, soft, limits, n_e: int) -> ca.Function:
    """``(x_k, s_k, x_{k+1}, ref, d, M) -> (jx, js, defect, hx, gx, c, cx)`` (SX).

    ``step``: ``F(x, s, d) -> x_next``; ``error(x, ref)`` (``n_e``,) the state error;
    ``soft(x)`` the soft quantities, relative to ``limits`` in ``c``; ``M`` (n_e, n_e)
    the stage's state weight. ``jx = -dF/dx_k``, ``js = -dF/ds_k`` (the defect's
    Jacobians), ``defect = x_{k+1} - F``, ``hx`` the upper triangle of ``E' M E``,
    ``gx = E' M e``, ``cx = dc/dx_{k+1}``. The matrix blocks keep their structural
    sparsity (the soft rows see 5 of the states); the vectors are dense.
    """
    n_x, n = step.size1_in(0), step.size1_in(1)
    sym = ca.SX.sym
    xk, sk, xn = sym("xk", n_x), sym("sk", n), sym("xn", n_x)
    ref, d, weight = sym("ref", n_e), sym("d", step.size1_in(2)), sym("M", n_e, n_e)
    predicted = step(xk, sk, d)
    jac = -reverse_jacobian(predicted, ca.vertcat(xk, sk))
    e = error(xn, ref)
    e_x = ca.jacobian(e, xn)
    c = soft(xn) / ca.DM(np.asarray(limits, dtype=float))
    hx = ca.triu(e_x.T @ (weight @ e_x))
    return ca.Function(
        "shooting_stage",
        [xk, sk, xn, ref, d, weight],
        [
            jac[:, :n_x],
            jac[:, n_x:],
            ca.densify(xn - predicted),
            hx,
            ca.densify(e_x.T @ (weight @ e)),
            ca.densify(c),
            ca.jacobian(c, xn),
        ],
        ["xk", "sk", "xn", "ref", "d", "M"],
        ["jx", "js", "defect", "hx", "gx", "c", "cx"],
    )
