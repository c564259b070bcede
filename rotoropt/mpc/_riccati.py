"""The RTI's QP without its inequality rows, solved exactly by a Riccati recursion.

On most control steps of a smooth flight no inequality row of the RTI's QP
(:mod:`rotoropt.mpc._rti`) is active: no soft limit is reached (so every relative slack
``sigma_k`` sits at zero), no rotor touches its box and no speed-loop voltage its range.
The QP's answer is then the answer of the equality-constrained problem with the slacks at
zero, an LQ problem on the linearised dynamics

    min sum_k 1/2 dx_{k+1}' H_k dx_{k+1} + g_k' dx_{k+1} + r/2 |ds_k|^2 + q_k' ds_k
    s.t. dx_0 = x0 - x_0,  dx_{k+1} = A_k dx_k + B_k ds_k + c_k,

solved by one backward Riccati sweep and one forward sweep: ``O(N (n_x^3 + n_x^2 n))``
operations instead of OSQP's scaling, KKT factorisation and ADMM iterations. The
Function built here evaluates the stage Jacobians and both sweeps in one call (compiled to
C with them) and also returns the linearised inequality rows at that answer, so the caller
can check them: when every row holds, the answer satisfies the QP's KKT conditions with
zero multipliers on all rows but ``sigma >= 0``, whose multiplier is the L1 weight
``rho_1 >= 0`` (the slacks' gradient at zero), so it *is* the QP's exact solution. When a
row does not hold, the caller solves the full QP.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from rotoropt._util.fast_call import BufferedFunction

__all__ = ["UnconstrainedStep", "riccati_function"]


def _backward_step(n_x: int, n: int, input_weight: float) -> ca.Function:
    """One backward Riccati step from ``(P, p)`` of ``x_{k+1}`` to those of ``x_k``.

    Inputs: ``P_{k+1}`` (n_x, n_x), ``p_{k+1}`` (n_x,), then the stage data ``A``, ``B``,
    ``c`` (``x_{k+1} = A x_k + B s_k + c``), the input gradient ``q`` and the cost on
    ``x_k`` itself (``H``, ``g``; zero for ``x_0``). Outputs ``P_k``, ``p_k``, the feedback
    ``K`` (n, n_x) and feed-forward ``kff`` (n,): ``ds_k = K dx_k + kff``.
    """
    sym = ca.SX.sym
    p_mat, p_vec = sym("P", n_x, n_x), sym("p", n_x)
    a, b, c = sym("A", n_x, n_x), sym("B", n_x, n), sym("c", n_x)
    q, h, g = sym("q", n), sym("H", n_x, n_x), sym("g", n_x)
    pb = p_mat @ b
    q_uu = input_weight * ca.DM.eye(n) + b.T @ pb
    q_ux = pb.T @ a
    next_gradient = p_mat @ c + p_vec
    q_u = q + b.T @ next_gradient
    # Q_uu = r I + B' P B is positive definite (r > 0, P >= 0).
    gain = -ca.solve(q_uu, ca.horzcat(q_ux, q_u))
    k_mat, k_vec = gain[:, :n_x], gain[:, n_x]
    new_p = a.T @ p_mat @ a + q_ux.T @ k_mat + h
    new_p = (new_p + new_p.T) / 2  # keep P symmetric against rounding
    new_vec = a.T @ next_gradient + q_ux.T @ k_vec + g
    return ca.Function(
        "riccati_back",
        [p_mat, p_vec, a, b, c, q, h, g],
        [new_p, new_vec, k_mat, k_vec],
        ["P", "p", "A", "B", "c", "q", "H", "g"],
        ["P_k", "p_k", "K", "kff"],
    )


def _forward_step(n_x: int, n: int) -> ca.Function:
    """``(dx_k, A, B, c, K, kff) -> (dx_{k+1}, ds_k)``."""
    sym = ca.SX.sym
    x, a, b, c = sym("dx", n_x), sym("A", n_x, n_x), sym("B", n_x, n), sym("c", n_x)
    k_mat, k_vec = sym("K", n, n_x), sym("kff", n)
    u = k_mat @ x + k_vec
    return ca.Function("riccati_forward", [x, a, b, c, k_mat, k_vec], [a @ x + b @ u + c, u])


def riccati_function(stages: ca.Function, horizon: int, n_x: int, n: int, n_e: int,
                     input_weight: float, voltage=None) -> ca.Function:  # fmt: skip
    """The unconstrained RTI step of :class:`~rotoropt.mpc._rti.ShootingQp` as one Function.

    Parameters
    ----------
    stages : casadi.Function
        The QP's mapped stage Function ``(x_k, s_k, x_{k+1}, ref, d, W) -> (jx, js,
        defect, hx, gx, c, cx)`` over ``horizon`` stages (``jx = -A_k``, ``js = -B_k``).
    horizon, n_x, n, n_e : int
        Steps, states, inputs and state errors.
    input_weight : float
        ``r``, the weight of the inputs' deviation from their references.
    voltage : (a_c, a_s), optional
        The speed-loop voltage rows ``a_c s_k + a_s x_k[12:]`` (each (n,)).

    Returns
    -------
    casadi.Function
        ``(w, x0, ref, s_ref, d, W, low, high, v_low, v_high) -> (dw, margin, total)``: the step
        ``dw`` of the iterate (states, inputs, and the slacks to zero) and the smallest
        margin of the QP's inequality rows at ``w + dw``: the soft rows with zero slack
        (``1 - |c_k + C_k dx_{k+1}|``, the quantities relative to their limits), the
        input box ``[low, high]`` and the voltage range ``[v_low, v_high]`` (each (N n,);
        empty without ``voltage``). ``margin >= 0``: every row holds. ``total``, the sum
        of ``dw``, is finite only when every entry is.
    """
    n_xs, n_s = n_x * (horizon + 1), n * horizon
    sym = ca.MX.sym
    w = sym("w", n_xs + n_s + horizon)
    x0, ref, s_ref = sym("x0", n_x), sym("ref", n_e * horizon), sym("s_ref", n_s)
    d, weights = sym("d", stages.size1_in(4)), sym("W", stages.nnz_in(5))
    states = ca.reshape(w[:n_xs], n_x, horizon + 1)
    inputs = ca.reshape(w[n_xs : n_xs + n_s], n, horizon)
    jx, js, defect, hx, gx, c, cx = stages(
        states[:, :horizon],
        inputs,
        states[:, 1:],
        ca.reshape(ref, n_e, horizon),
        d,
        ca.reshape(weights, stages.size_in(5)),
    )
    a_all, b_all, c_all = -jx, -js, -ca.reshape(defect, n_x, horizon)
    gx = ca.reshape(gx, n_x, horizon)
    q_all = input_weight * (inputs - ca.reshape(s_ref, n, horizon))
    # The cost on x_k for k = 0..N-1 (none on x_0) and the terminal (P, p) = cost on x_N.
    h_cost = ca.horzcat(ca.MX.zeros(n_x, n_x), hx[:, : n_x * (horizon - 1)])
    g_cost = ca.horzcat(ca.MX.zeros(n_x, 1), gx[:, : horizon - 1])
    back = _backward_step(n_x, n, input_weight).mapaccum("riccati_sweep", horizon, 2)
    order = list(range(horizon - 1, -1, -1))

    def reverse(matrix, width):  # stage blocks of ``width`` columns in reverse order
        return ca.horzcat(*[matrix[:, k * width : (k + 1) * width] for k in order])

    _, _, gains, feedforward = back(
        ca.densify(hx[:, n_x * (horizon - 1) :]),
        gx[:, horizon - 1],
        reverse(a_all, n_x),
        reverse(b_all, n),
        reverse(c_all, 1),
        reverse(q_all, 1),
        reverse(h_cost, n_x),
        reverse(g_cost, 1),
    )
    forward = _forward_step(n_x, n).mapaccum("riccati_rollout", horizon, 1)
    dx0 = x0 - states[:, 0]
    dx_next, ds = forward(dx0, a_all, b_all, c_all, reverse(gains, n_x), reverse(feedforward, 1))
    dx = ca.horzcat(dx0, dx_next)
    # Linearised soft rows at x_1..x_N: c_k + C_k dx_{k+1}, C_k the (n_c, n_x) blocks.
    n_c = c.numel() // horizon
    c = ca.reshape(c, n_c, horizon)
    soft = [c[:, k] + cx[:, k * n_x : (k + 1) * n_x] @ dx[:, k + 1] for k in range(horizon)]
    low, high = sym("low", n_s), sym("high", n_s)
    s_new = ca.vec(inputs + ds)
    margins = [1 - ca.fabs(ca.vertcat(*soft)), s_new - low, high - s_new]
    n_v = 0 if voltage is None else n_s
    v_low, v_high = sym("v_low", n_v), sym("v_high", n_v)
    if voltage is not None:
        a_c, a_s = (ca.repmat(ca.DM(v), 1, horizon) for v in voltage)
        rotors = states[12:, :horizon] + dx[12:, :horizon]
        volts = ca.vec(a_c * (inputs + ds) + a_s * rotors)
        margins += [volts - v_low, v_high - volts]
    dw = ca.vertcat(ca.vec(dx), ca.vec(ds), -w[n_xs + n_s :])
    # fmin drops NaN operands (C's fmin), so the margin cannot flag a non-finite step: the
    # sum of the step does (NaN or infinite as soon as one entry is).
    return ca.Function(
        "shooting_riccati",
        [w, x0, ref, s_ref, d, weights, low, high, v_low, v_high],
        [dw, ca.mmin(ca.vertcat(*margins)), ca.sum1(dw)],
        ["w", "x0", "ref", "s_ref", "d", "W", "low", "high", "v_low", "v_high"],
        ["dw", "margin", "total"],
    )


class UnconstrainedStep:
    """The Riccati answer of the RTI QP, used when it is the QP's solution.

    ``function`` is :func:`riccati_function`'s (compiled or not). :meth:`try_step` returns
    the new iterate, or ``None`` when an inequality row of the QP would not hold (or a
    value is not finite): then the full QP must be solved.
    """

    def __init__(self, function: ca.Function) -> None:
        self._function = BufferedFunction(function)
        self.enabled = True

    def set_weights(self, flat: np.ndarray) -> None:
        """The square roots of the state weights, flat as the stage Function takes them."""
        self._function.args[5][:] = flat

    def set_limits(self, box, voltage) -> None:
        """The input box ``(low, high)`` and the voltage range (or ``None``), each (N n,)."""
        args = self._function.args
        args[6][:], args[7][:] = box
        if voltage is not None:
            args[8][:], args[9][:] = voltage
        # A pinned input (a failed rotor's box is one point) is never met by the Riccati
        # answer: do not try while one is.
        self.enabled = bool(np.all(box[0] < box[1]))

    def try_step(self, w, x0, ref, s_ref, d) -> tuple[np.ndarray, np.ndarray] | None:
        """``(w_new, dw)`` if the unconstrained answer satisfies every row, else ``None``."""
        dw, margin, total = self._function(w, x0, ref, s_ref, d)
        if not (margin[0] >= 0.0 and math.isfinite(total[0])):
            return None
        return w + dw, dw.copy()
