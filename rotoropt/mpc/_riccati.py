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
Function built here takes the stage Jacobians (evaluated once per step by the caller and
shared with the OSQP route), runs both sweeps and also returns the linearised inequality
rows at that answer, so the caller can check them: when every row holds, the answer
satisfies the QP's KKT conditions with zero multipliers on all rows but ``sigma >= 0``,
whose multiplier is the L1 weight ``rho_1 >= 0`` (the slacks' gradient at zero), so it
*is* the QP's exact solution. When a row does not hold, the caller solves the full QP.

A pinned input (a failed rotor's box ``low = high``, :mod:`rotoropt.mpc._health`) is
eliminated from the sweep: its step is the known ``low - s_k``, and its box row, an
equality, takes whatever multiplier its gradient asks for, so the answer is still the QP's
exact solution whenever the other rows hold.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from rotoropt._util.fast_call import BufferedFunction
from rotoropt.physics._rigid_body import ROTOR_SPEEDS

__all__ = ["UnconstrainedStep", "riccati_function"]


def _backward_step(n_x: int, n: int, input_weight: float, a_pattern, b_pattern) -> ca.Function:
    """One backward Riccati step from ``(P, p)`` of ``x_{k+1}`` to those of ``x_k``.

    Inputs: ``P_{k+1}`` (its upper triangle), ``p_{k+1}`` (n_x,), then the stage data
    ``A``, ``B`` (with the sparsity patterns ``a_pattern``, ``b_pattern`` of the stage
    Jacobians), ``c`` (``x_{k+1} = A x_k + B s_k + c``), the input gradient ``q``, the cost
    on ``x_k`` itself (``H`` upper triangle, ``g``; zero for ``x_0``), the mask ``free``
    (n,) of the inputs that are not pinned and the pinned inputs' known steps ``delta``
    (n,). Outputs ``P_k`` (upper triangle), ``p_k``, the feedback ``K`` (n, n_x) and
    feed-forward ``kff`` (n,): ``ds_k = K dx_k + kff``.

    A pinned input is eliminated: its step is the known offset ``delta`` and the free
    inputs minimise the cost with it, so ``Q_uu`` is replaced by ``F Q_uu F + (I - F)``
    and the right-hand side by ``F (Q_ux, q_u + Q_uu delta_p)`` (``F = diag(free)``,
    ``delta_p = (I - F) delta``). With ``F (Q_uu K + Q_ux) = 0`` and ``F (Q_uu k + q_u)
    = 0`` the value update keeps its unconstrained form ``P = Q_xx + Q_ux' K``,
    ``p = q_x + Q_ux' k``. With every input free this is the plain recursion.
    """
    sym = ca.SX.sym
    p_upper = sym("P", ca.Sparsity.upper(n_x))
    p_mat, p_vec = ca.triu2symm(p_upper), sym("p", n_x)
    a, b, c = sym("A", a_pattern), sym("B", b_pattern), sym("c", n_x)
    q, h, g = sym("q", n), sym("H", ca.Sparsity.upper(n_x)), sym("g", n_x)
    free, delta = sym("free", n), sym("delta", n)
    pb = p_mat @ b
    q_uu = input_weight * ca.DM.eye(n) + b.T @ pb
    q_ux = pb.T @ a
    next_gradient = p_mat @ c + p_vec
    offset = (1 - free) * delta
    q_u = q + b.T @ next_gradient + q_uu @ offset
    reduced = q_uu * (free @ free.T) + ca.diag(1 - free)
    # F Q_uu F + (I - F) is positive definite (r > 0, P >= 0).
    gain = -ca.solve(reduced, ca.repmat(free, 1, n_x + 1) * ca.horzcat(q_ux, q_u))
    k_mat, k_vec = free * gain[:, :n_x], free * gain[:, n_x] + offset
    # The upper triangle only: P stays symmetric by construction.
    new_p = ca.triu(a.T @ p_mat @ a + q_ux.T @ k_mat) + h
    new_vec = a.T @ next_gradient + q_ux.T @ k_vec + g
    return ca.Function(
        "riccati_back",
        [p_upper, p_vec, a, b, c, q, h, g, free, delta],
        [new_p, new_vec, k_mat, k_vec],
        ["P", "p", "A", "B", "c", "q", "H", "g", "free", "delta"],
        ["P_k", "p_k", "K", "kff"],
    )


def _forward_step(n_x: int, n: int, input_weight: float, a_pattern, b_pattern) -> ca.Function:
    """``(dx_k, A, B, c, K, kff, q, P_{k+1}, p_{k+1}) -> (dx_{k+1}, ds_k, g_k)``, with
    ``g_k = q + r ds_k + B' (P_{k+1} dx_{k+1} + p_{k+1})`` the cost's gradient in ``s_k``
    along the dynamics: the multiplier of a pinned input's box row (``P`` upper triangle)."""
    sym = ca.SX.sym
    x, a, b, c = sym("dx", n_x), sym("A", a_pattern), sym("B", b_pattern), sym("c", n_x)
    k_mat, k_vec, q = sym("K", n, n_x), sym("kff", n), sym("q", n)
    p_upper, p_vec = sym("P", ca.Sparsity.upper(n_x)), sym("p", n_x)
    u = k_mat @ x + k_vec
    x_next = a @ x + b @ u + c
    gradient = q + input_weight * u + b.T @ (ca.triu2symm(p_upper) @ x_next + p_vec)
    return ca.Function(
        "riccati_forward",
        [x, a, b, c, k_mat, k_vec, q, p_upper, p_vec],
        [x_next, u, gradient],
    )


def _reverse(matrix, width: int, horizon: int):
    """The stage blocks of ``width`` columns of ``matrix`` in reverse order."""
    blocks = [matrix[:, k * width : (k + 1) * width] for k in range(horizon)]
    return ca.horzcat(*reversed(blocks))


def _sweeps(data: dict, horizon: int, n_x: int, n: int, input_weight: float):
    """Backward and forward Riccati sweeps: ``(dx (n_x, N + 1), ds (n, N), g (n, N))``,
    ``g`` the cost's gradient in the inputs (:func:`_forward_step`).

    ``data``: the stage Function's outputs as MX (``jx, js, defect, hx, gx``), the input
    gradients ``q`` (n, N), the masks ``free`` and known steps ``delta`` (n, N), and
    ``dx0`` the measured state's step."""
    a_all, b_all = -data["jx"], -data["js"]
    c_all = -ca.reshape(data["defect"], n_x, horizon)
    hx, gx = data["hx"], ca.reshape(data["gx"], n_x, horizon)
    # The cost on x_k for k = 0..N-1 (none on x_0) and the terminal (P, p) = cost on x_N.
    zero = ca.MX(ca.Sparsity.upper(n_x), 0)
    h_cost = ca.horzcat(zero, hx[:, : n_x * (horizon - 1)])
    g_cost = ca.horzcat(ca.MX.zeros(n_x, 1), gx[:, : horizon - 1])
    patterns = (a_all[:, :n_x].sparsity(), b_all[:, :n].sparsity())
    back = _backward_step(n_x, n, input_weight, *patterns).mapaccum("riccati_sweep", horizon, 2)
    rev = lambda m, width: _reverse(m, width, horizon)  # noqa: E731
    terminal = (hx[:, n_x * (horizon - 1) :], gx[:, horizon - 1])
    matrices, vectors, gains, feedforward = back(
        *terminal,
        rev(a_all, n_x),
        rev(b_all, n),
        rev(c_all, 1),
        rev(data["q"], 1),
        rev(h_cost, n_x),
        rev(g_cost, 1),
        rev(data["free"], 1),
        rev(data["delta"], 1),
    )
    # (P, p) of x_{k+1}, k = 0..N-1: the sweep's outputs for x_1..x_{N-1}, then x_N's.
    forward = _forward_step(n_x, n, input_weight, *patterns)
    dx0 = data["dx0"]
    dx_next, ds, gradient = forward.mapaccum("riccati_rollout", horizon, 1)(
        dx0,
        a_all,
        b_all,
        c_all,
        rev(gains, n_x),
        rev(feedforward, 1),
        data["q"],
        ca.horzcat(_reverse(matrices[:, : n_x * (horizon - 1)], n_x, horizon - 1), terminal[0]),
        ca.horzcat(_reverse(vectors[:, : horizon - 1], 1, horizon - 1), terminal[1]),
    )
    return ca.horzcat(dx0, dx_next), ds, gradient


def _margins(data: dict, dx, ds, horizon: int, n_x: int, voltage):
    """The QP's inequality rows at the step, relative to their limits: the soft rows with
    zero slack (``1 - |c_k + C_k dx_{k+1}|``), the input box of the free inputs (a pinned
    input's step is its known offset, so its rows hold) and the voltage range."""
    c, cx, inputs, free = data["c"], data["cx"], data["inputs"], data["free"]
    gradient, side = data["gradient"], data["side"]
    n_c = c.numel() // horizon
    c = ca.reshape(c, n_c, horizon)
    soft = [c[:, k] + cx[:, k * n_x : (k + 1) * n_x] @ dx[:, k + 1] for k in range(horizon)]
    s_new = inputs + ds
    low, high = (ca.reshape(data[key], s_new.shape) for key in ("low", "high"))
    margins = [1 - ca.fabs(ca.vertcat(*soft)), ca.vec(free * (s_new - low)),
               ca.vec(free * (high - s_new)), ca.vec(side * gradient)]  # fmt: skip
    if voltage is not None:
        a_c, a_s = (ca.repmat(ca.DM(v), 1, horizon) for v in voltage)
        rotors = data["states"][ROTOR_SPEEDS, :horizon] + dx[ROTOR_SPEEDS, :horizon]
        volts = ca.vec(a_c * s_new + a_s * rotors)
        margins += [volts - data["v_low"], data["v_high"] - volts]
    return ca.mmin(ca.vertcat(*margins))


_LIMITS = ("w", "x0", "s_ref", "low", "high", "v_low", "v_high", "free", "pin", "side")
_STAGE = ("jx", "js", "defect", "hx", "gx", "c", "cx")
_NAMES = _LIMITS + _STAGE
"""The inputs of :func:`riccati_function`, in order: the iterate and the limits, then the
stage Function's outputs."""


def _arguments(stages, horizon: int, n_x: int, n: int, voltage: bool) -> dict:
    """The MX inputs of :func:`riccati_function` by name (the voltage range empty without
    voltage rows; the stage data with the mapped stage Function's sparsity)."""
    n_s, n_v = n * horizon, n * horizon if voltage else 0
    sizes = {
        "w": n_x * (horizon + 1) + n_s + horizon,
        "x0": n_x,
        "s_ref": n_s,
        "low": n_s,
        "high": n_s,
        "v_low": n_v,
        "v_high": n_v,
        "free": n_s,
        "pin": n_s,
        "side": n_s,
    }
    args = {name: ca.MX.sym(name, sizes[name]) for name in _LIMITS}
    args.update({name: ca.MX.sym(name, stages.sparsity_out(i)) for i, name in enumerate(_STAGE)})
    return args


def riccati_function(stages: ca.Function, horizon: int, n_x: int, n: int,
                     input_weight: float, voltage=None) -> ca.Function:  # fmt: skip
    """The unconstrained RTI step of :class:`~rotoropt.mpc._rti.ShootingQp` as one Function,
    from the stage Jacobians (evaluated once per step and shared with the OSQP route and
    the second, pinned sweep).

    Parameters
    ----------
    stages : casadi.Function
        The QP's mapped stage Function ``(x_k, s_k, x_{k+1}, ref, d, M) -> (jx, js,
        defect, hx, gx, c, cx)`` over ``horizon`` stages
        (:func:`~rotoropt.mpc._shooting_stage.stage_function`; ``jx = -A_k``, ``js = -B_k``):
        its outputs' sparsity.
    horizon, n_x, n : int
        Steps, states and inputs.
    input_weight : float
        ``r``, the weight of the inputs' deviation from their references.
    voltage : (a_c, a_s), optional
        The speed-loop voltage rows ``a_c s_k + a_s x_k[12:]`` (each (n,)).

    Returns
    -------
    casadi.Function
        ``(w, x0, s_ref, low, high, v_low, v_high, free, pin, side, jx, js, defect, hx,
        gx, c, cx) -> (dw, margin, total)``: the step ``dw`` (states, inputs, the slacks to
        zero) and the smallest margin at ``w + dw`` of the soft rows with zero slack (``1 -
        |c_k + C_k dx_{k+1}|``), the input box ``[low, high]``, the voltage range (each (N
        n,), empty without ``voltage``) and the pins' multipliers (``side`` times the
        cost's gradient in each input: +1 for a pin at a lower bound, -1 at an upper one,
        0 for none or a failed rotor's). ``free`` (N n,) is 0 for an input pinned at
        ``pin``. ``total``, the sum of ``dw``, is finite only when every entry is.
    """
    n_xs, n_s = n_x * (horizon + 1), n * horizon
    args = _arguments(stages, horizon, n_x, n, voltage is not None)
    w, x0, s_ref = args["w"], args["x0"], args["s_ref"]
    states = ca.reshape(w[:n_xs], n_x, horizon + 1)
    inputs = ca.reshape(w[n_xs : n_xs + n_s], n, horizon)
    data = {key: args[key] for key in (*_STAGE, "low", "high", "v_low", "v_high")}
    data.update(states=states, inputs=inputs)
    data.update({key: ca.reshape(args[key], n, horizon) for key in ("free", "pin", "side")})
    data["q"] = input_weight * (inputs - ca.reshape(s_ref, n, horizon))
    data["delta"] = data["pin"] - inputs
    data["dx0"] = x0 - states[:, 0]
    dx, ds, data["gradient"] = _sweeps(data, horizon, n_x, n, input_weight)
    margin = _margins(data, dx, ds, horizon, n_x, voltage)
    dw = ca.vertcat(ca.vec(dx), ca.vec(ds), -w[n_xs + n_s :])
    # fmin drops NaN operands (C's fmin), so the margin cannot flag a non-finite step: the
    # sum of the step does (NaN or infinite as soon as one entry is).
    return ca.Function(
        "shooting_riccati",
        [args[k] for k in _NAMES],
        [dw, margin, ca.sum1(dw)],
        list(_NAMES),
        ["dw", "margin", "total"],
    )


class UnconstrainedStep:
    """The Riccati answer of the RTI QP, used when it is the QP's solution.

    ``function`` is :func:`riccati_function`'s (compiled or not); ``inputs`` the slice of
    the inputs in the iterate. :meth:`solve` takes the stage Function's outputs at the
    iterate and returns the new iterate, or ``None`` when it cannot give the QP's solution
    (then the full QP must be solved): first with only the failed rotors pinned; if a row
    does not hold, once more with every input that left its box pinned at the bound it
    crossed (a guess of the active set: the opposite rotor of a failed one on a PNPNPN
    hexacopter sits at zero speed), on the same stage data. That answer is the QP's
    solution when every other row holds and each such pin's multiplier (the cost's
    gradient in that input) pushes against its bound.
    """

    def __init__(self, function: ca.Function, inputs: slice) -> None:
        self._function = BufferedFunction(function)
        self._inputs = inputs
        self._free = self._pin = None
        self.second_pass = False
        """The last :meth:`solve` ran the second, pinned sweep."""
        arg = dict(zip(_NAMES, self._function.args, strict=True))
        self._stage_args = [arg[name] for name in _STAGE]
        self._low, self._high, self._volts = arg["low"], arg["high"], (arg["v_low"], arg["v_high"])
        self._pin_args = [arg[name] for name in ("free", "pin", "side")]

    def set_limits(self, box, voltage) -> None:
        """The input box ``(low, high)`` and the voltage range (or ``None``), each (N n,)."""
        self._low[:], self._high[:] = box
        if voltage is not None:
            self._volts[0][:], self._volts[1][:] = voltage
        # A pinned input (a failed rotor's box is one point) is eliminated by the sweep.
        self._free = (box[0] < box[1]).astype(float)
        self._pin = np.array(box[0], dtype=float)
        self._pins(self._free, self._pin, 0.0)

    def _pins(self, free, pin, side) -> None:
        args = self._pin_args
        args[0][:], args[1][:], args[2][:] = free, pin, side

    def solve(self, w, x0, s_ref, stage_data) -> tuple[np.ndarray, np.ndarray] | None:
        """``(w_new, dw)`` if the Riccati answer is the QP's solution, else ``None``.

        ``stage_data``: the stage Function's outputs ``(jx, js, defect, hx, gx, c, cx)``
        at ``w`` (flat nonzeros); ``s_ref`` (N n,) the input references.
        """
        for target, value in zip(self._stage_args, stage_data, strict=True):
            target[:] = value
        self.second_pass = False
        dw, margin, total = self._function(w, x0, s_ref)
        if margin[0] >= 0.0 and math.isfinite(total[0]):
            return w + dw, dw.copy()
        if not math.isfinite(total[0]):
            return None
        low, high = self._low, self._high
        s_new = w[self._inputs] + dw[self._inputs]
        below, above = (s_new < low) & (self._free > 0), (s_new > high) & (self._free > 0)
        if not (below.any() or above.any()):
            return None  # a soft or voltage row: OSQP
        pinned = below | above
        side = below.astype(float) - above
        self._pins(
            np.where(pinned, 0.0, self._free),
            np.where(above, high, np.where(below, low, self._pin)),
            side,
        )
        # The same linearisation: only the sweeps run again, not the stage Jacobians.
        self.second_pass = True
        try:
            dw, margin, total = self._function()
        finally:
            self._pins(self._free, self._pin, 0.0)
        if margin[0] >= 0.0 and math.isfinite(total[0]):
            return w + dw, dw.copy()
        return None
