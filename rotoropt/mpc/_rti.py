"""The structured Gauss-Newton QP of a multiple-shooting problem, solved with OSQP.

Variables ``w = (x_0..x_N, s_0..s_{N-1}, sigma_1..sigma_N)``, one relative slack
``sigma_k >= 0`` per step for its soft rows. The stage ``k`` terms
depend only on ``(x_k, s_k, x_{k+1})``, so one CasADi stage Function, mapped over the
horizon, gives every Jacobian block; numpy scatters the blocks into the fixed
sparsity of OSQP's ``P`` and ``A`` (set up once), and each SQP step only replaces
values (``update``), which refactorises the KKT matrix but never re-analyses it.

Cost: ``sum_k |W_k e(x_{k+1}, r_{k+1})|^2 + r |s_k - s_ref,k|^2 + rho_2 sigma_k^2
+ 2 rho_1 sigma_k`` (halved in the QP); constraints: ``x_0 = x0``, ``x_{k+1} = F(x_k,
s_k, d)``, ``s_min <= s_k <= s_max``, ``|c(x_{k+1})| <= limits (1 + sigma_k)``,
``sigma_k >= 0`` and optional linear rows ``low <= a_c s_k + a_s x_k[12:] <= high``
(the speed loop's voltage).

Every step is guarded, so that one bad QP never poisons the next linearisation point:

- a QP answer that is not exact (stopped by the iteration budget or the opt-in
  wall-clock cap, or "solved inaccurate") is not applied as a full SQP step: its inputs
  (clipped into the box) are kept and the states are re-simulated from them;
- a non-finite linearisation, a failed matrix update (OSQP's return code; its last good
  matrices are restored) or an unusable answer re-initialises the plan by a forward
  simulation of the current inputs from the measured state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import osqp

from rotoropt._util.codegen import compiled_or_vm
from rotoropt._util.fast_call import BufferedFunction
from rotoropt.mpc._osqp_call import report, solver_output_to_log, update_failed
from rotoropt.mpc._qp_pattern import Triplets
from rotoropt.mpc._riccati import UnconstrainedStep, riccati_function
from rotoropt.mpc._shooting_stage import stage_function
from rotoropt.physics._rigid_body import N_BODY_STATES, ROTOR_SPEEDS

__all__ = ["ShootingQp", "SqpStep"]
# OSQP reads bounds at or beyond this value as infinite (OSQP_INFTY).
_INFINITY = 1e30


@dataclass(frozen=True, eq=False)
class SqpStep:
    """One guarded SQP step (see the module notes)."""

    w: np.ndarray
    """The new iterate ``(x_0..x_N, s_0..s_{N-1}, sigma_1..sigma_N)``."""
    solved: bool
    """The QP gave a usable answer (``False``: the plan was re-initialised)."""
    guarded: bool
    """The answer was inexact: its inputs kept, its states re-simulated."""
    iteration_limited: bool
    time_limited: bool
    iterations: int
    unconstrained: bool = False  # the Riccati answer, no row active (no OSQP solve)


class ShootingQp:
    """One Gauss-Newton SQP step of a multiple-shooting MPC at a time.

    Parameters
    ----------
    step : casadi.Function
        ``F(x, s, d) -> x_next``, the discrete dynamics.
    error : callable
        ``error(x, ref) -> e`` (CasADi), the state error weighted in the cost.
    soft : callable
        ``soft(x) -> c`` (CasADi), the quantities with soft limits.
    weights : (N, n_e, n_e) array
        Square roots ``W_k`` of the state weights (the last one the terminal weight).
    input_weight, slack_weight : float
        Weights of the inputs and of the squared relative slacks.
    box : ((n,), (n,)) arrays
        Input bounds; ``limits`` (n_c,) the soft limits.
    settings : dict
        OSQP settings.
    slack_linear : float
        L1 weight on the relative slacks.
    voltage : ((n,), (n,), (n,), (n,)) arrays, optional
        ``(a_c, a_s, low, high)``: the rows ``low <= a_c s_k + a_s x_k[12:] <= high``.
    compiled : bool, optional
        Compile the stage Jacobians to C (cached on disk): ``None`` when a compiler is
        there, ``True`` to require it, ``False`` for CasADi's SX virtual machine.
    riccati : bool
        Try the exact answer without the inequality rows first (:mod:`rotoropt.mpc._riccati`),
        OSQP only when a row would not hold; ``False``: OSQP on every step.
    """

    def __init__(self, step, error, soft, weights, input_weight, slack_weight, box, limits,
                 settings, *, slack_linear: float = 0.0, voltage=None,
                 compiled: bool | None = None, riccati: bool = True) -> None:  # fmt: skip
        horizon, n_e, _ = weights.shape
        n_x, n = step.size1_in(0), step.size1_in(1)
        stage = stage_function(step, error, soft, limits, n_e)
        self._block_patterns = [
            (np.array(stage.sparsity_out(i).get_triplet()[0]),
             np.array(stage.sparsity_out(i).get_triplet()[1]))
            for i in (0, 1, 3, 6)
        ]  # fmt: skip
        n_c = stage.size1_out(5)
        mapped = stage.map("shooting_stages", "serial", horizon, [4], [])
        self._unconstrained = None
        if riccati:
            linear = None if voltage is None else voltage[:2]
            fast = riccati_function(mapped, horizon, n_x, n, input_weight, linear)
            inputs = slice(n_x * (horizon + 1), n_x * (horizon + 1) + n * horizon)
            self._unconstrained = UnconstrainedStep(compiled_or_vm(fast, compiled)[0], inputs)
        mapped, self.compiled = compiled_or_vm(mapped, compiled)
        self._stages = BufferedFunction(mapped)
        # x_1..x_N from x_0 and the inputs (the disturbance repeated per step).
        rollout = step.mapaccum("shooting_rollout", horizon)
        self._rollout = BufferedFunction(compiled_or_vm(rollout, compiled)[0])
        self.set_weights(weights)
        self.horizon, self.n_x, self.n, self.n_c = horizon, n_x, n, n_c
        self.sizes = (n_x * (horizon + 1), n * horizon, horizon)
        self._input_weight, self._slack_weight = input_weight, slack_weight
        self._slack_linear = slack_linear
        self._box = (np.tile(box[0], horizon), np.tile(box[1], horizon))
        self._voltage = self._volt_limits = None
        if voltage is not None:
            a_c, a_s, low, high = (np.asarray(v, dtype=float) for v in voltage)
            self._volt_limits = (np.tile(low, horizon), np.tile(high, horizon))
            self._voltage = (a_c, a_s, *self._volt_limits)
        self._build_patterns()
        self._setup(settings)
        self.set_box(*box, np.zeros(n, dtype=bool))

    # --------------------------------------------------------------- layout
    def _build_patterns(self) -> None:
        """The fixed sparsity of OSQP's ``P`` and ``A``, and where each entry's value comes
        from in the value vector ``[1, -1, jac_x, jac_s, hess, soft_jac, r, rho, a_c, a_s]``."""
        horizon, n = self.horizon, self.n
        patterns = dict(zip(("jx", "js", "hx", "cx"), self._block_patterns, strict=True))
        nnz = {key: len(r) for key, (r, _) in patterns.items()}
        sizes = [1, 1, nnz["jx"] * horizon, nnz["js"] * horizon, nnz["hx"] * horizon]
        sizes += [nnz["cx"] * horizon, 1, 1, n, n]
        start = np.cumsum([0, *sizes])
        bases = dict(zip(("jx", "js", "hx", "cx"), start[2:6], strict=True))

        def block(key, k, rows0, cols0):
            # A mapped output is the stages' blocks side by side: stage k's nonzeros are
            # contiguous, in the order of the single block's pattern.
            r, c = patterns[key]
            return rows0 + r, cols0 + c, bases[key] + k * nnz[key] + np.arange(nnz[key])

        self._constraint_pattern(block, start)
        self._hessian_pattern(block, start)
        self._values = np.zeros(start[-1])
        one, minus, rw, sw, ac, as_ = (start[i] for i in (0, 1, 6, 7, 8, 9))
        self._values[[one, minus, rw, sw]] = (1.0, -1.0, self._input_weight, self._slack_weight)
        if self._voltage is not None:
            self._values[ac : ac + n], self._values[as_ : as_ + n] = self._voltage[:2]
        self._slices = [slice(start[i], start[i + 1]) for i in (2, 3, 4, 5)]
        self._q = np.zeros(sum(self.sizes))
        self._lower, self._upper = np.zeros(self.n_rows), np.zeros(self.n_rows)

    def _constraint_pattern(self, block, start) -> None:
        """``A``: ``x_0 = x0``, the defects, the soft rows, ``sigma >= 0``, the voltage rows
        and the input box, in that order."""
        horizon, n_x, n, n_c = self.horizon, self.n_x, self.n, self.n_c
        o_s, o_c = self.sizes[0], self.sizes[0] + self.sizes[1]
        one, minus, ac, as_ = (start[i] for i in (0, 1, 8, 9))
        out = Triplets()
        out.add(np.arange(n_x), np.arange(n_x), one)  # x_0 = x0
        for k in range(horizon):
            r0 = n_x * (k + 1)
            out.add(*block("jx", k, r0, n_x * k))
            out.add(*block("js", k, r0, o_s + n * k))
            out.add(r0 + np.arange(n_x), n_x * (k + 1) + np.arange(n_x), one)
        n_eq = n_x * (horizon + 1)
        # Soft rows: c_k - sigma_k <= 1, then c_k + sigma_k >= -1, then sigma_k >= 0.
        for side, sign in enumerate((minus, one)):
            for k in range(horizon):
                r0 = n_eq + n_c * (k + side * horizon)
                out.add(*block("cx", k, r0, n_x * (k + 1)))
                out.add(r0 + np.arange(n_c), np.full(n_c, o_c + k), sign)
        n_rows = n_eq + 2 * n_c * horizon
        out.add(n_rows + np.arange(horizon), o_c + np.arange(horizon), one)
        n_rows += horizon
        if self._voltage is not None:
            k_rows = n_rows + np.arange(n * horizon)
            out.add(k_rows, o_s + np.arange(n * horizon), ac + np.tile(np.arange(n), horizon))
            rotor = np.array(
                [n_x * k + N_BODY_STATES + i for k in range(horizon) for i in range(n)]
            )
            out.add(k_rows, rotor, as_ + np.tile(np.arange(n), horizon))
            n_rows += n * horizon
        self._v_rows = n_rows
        out.add(n_rows + np.arange(n * horizon), o_s + np.arange(n * horizon), one)
        self.n_eq, self.n_rows = n_eq, n_rows + n * horizon
        self._a_tags, self._a_src = out.pattern((self.n_rows, sum(self.sizes)))

    def _hessian_pattern(self, block, start) -> None:
        """``P`` (upper triangle): the state blocks, the inputs' and the slacks' weights."""
        horizon, n_x, n = self.horizon, self.n_x, self.n
        o_s, o_c = self.sizes[0], self.sizes[0] + self.sizes[1]
        out = Triplets()
        for k in range(horizon):
            out.add(*block("hx", k, n_x * (k + 1), n_x * (k + 1)))
        out.add(o_s + np.arange(n * horizon), o_s + np.arange(n * horizon), start[6])
        out.add(o_c + np.arange(horizon), o_c + np.arange(horizon), start[7])
        n_w = sum(self.sizes)
        self._p_tags, self._p_src = out.pattern((n_w, n_w), upper=True)

    def _setup(self, settings: dict) -> None:
        self._settings = settings
        self._real_time = settings["time_limit"] if settings["time_limit"] < 1e9 else None
        # Warm start of the duals: each sigma >= 0 row holds the L1 weight while no soft
        # limit is active (ADMM builds that up slowly).
        self._y0 = np.zeros(self.n_rows)
        start = self.n_eq + 2 * self.n_c * self.horizon
        self._y0[start : start + self.horizon] = -self._slack_linear
        self.reset()

    def set_weights(self, weights: np.ndarray) -> None:
        """The square roots ``W_k`` (N, n_e, n_e) of the state weights, from now on."""
        # The stages take the weights M_k = W_k' W_k (see rotoropt.mpc._shooting_stage).
        squares = [wk.T @ wk for wk in weights]
        self._stages.args[5][:] = np.concatenate([m.ravel(order="F") for m in squares])

    def set_box(self, low: np.ndarray, high: np.ndarray, released: np.ndarray) -> None:
        """Input box (n,) per step, and the rotors (n,) bool whose voltage rows are
        released (a failed rotor's)."""
        self._box = (np.tile(low, self.horizon), np.tile(high, self.horizon))
        if self._voltage is not None:
            free = np.tile(np.asarray(released, dtype=bool), self.horizon)
            v_low, v_high = self._volt_limits
            self._voltage = (
                *self._voltage[:2],
                np.where(free, -_INFINITY, v_low),
                np.where(free, _INFINITY, v_high),
            )
        if self._unconstrained is not None:
            volts = None if self._voltage is None else self._voltage[2:]
            self._unconstrained.set_limits(self._box, volts)

    def reset(self) -> None:
        """A new OSQP solver (about 1 ms) and a cold warm start. OSQP's scaling carries
        round-off from every earlier matrix update into the next, so only a fresh solver
        makes a flight independent of the flights before it."""
        n_w = sum(self.sizes)
        p = self._p_tags.copy()
        p.data = np.ones_like(p.data)
        a = self._a_tags.copy()
        a.data = np.ones_like(a.data)
        self._solver = osqp.OSQP()
        with solver_output_to_log():
            self._solver.setup(
                p, np.zeros(n_w), a, -np.ones(self.n_rows), np.ones(self.n_rows),
                **self._settings,
            )  # fmt: skip
        self._core = getattr(self._solver, "_solver", None)
        self._good = (p.data, a.data)
        self._warm = (np.zeros(n_w), self._y0)

    def simulate(self, w: np.ndarray, x0: np.ndarray, d: np.ndarray) -> np.ndarray:
        """``w`` with its inputs clipped into the box and its states ``x_0..x_N`` simulated
        from ``x0`` under those inputs (slacks kept, made non-negative)."""
        n_xs, n_s, _ = self.sizes
        out = w.copy()
        s = np.minimum(np.maximum(w[n_xs : n_xs + n_s], self._box[0]), self._box[1])
        out[n_xs : n_xs + n_s] = s
        out[n_xs + n_s :] = np.maximum(w[n_xs + n_s :], 0.0)
        (states,) = self._rollout(x0, s, np.tile(d, self.horizon))
        if np.all(np.isfinite(states)):  # a non-finite measurement keeps w's states
            out[: self.n_x] = x0
            out[self.n_x : n_xs] = states
        return out

    # -------------------------------------------------------------- solving
    def step(self, w: np.ndarray, x0: np.ndarray, ref: np.ndarray, s_ref: np.ndarray,
             d: np.ndarray) -> SqpStep:  # fmt: skip
        """One guarded SQP step from ``w``.

        ``ref`` (N, n_e) references of ``x_1..x_N``; ``s_ref`` (N, n) input references.
        """
        # The stage Jacobians once per step, for the Riccati answer and OSQP alike.
        jx, js, dfc, hx, gx, c, cx = data = self._stage_data(w, ref, d)
        if self._unconstrained is not None:
            found = self._unconstrained.solve(w, x0, s_ref.ravel(), data)
            if found is not None:
                # The next OSQP solve starts from this step (its duals from scratch).
                self._warm = (found[1], self._y0)
                return SqpStep(found[0], True, False, False, False, 0, unconstrained=True)
        if not all(np.all(np.isfinite(v)) for v in (jx, js, dfc, hx, gx, c, cx)):
            return self._reinitialise(w, x0, d, 0)
        values = self._values
        for piece, part in zip(self._slices, (jx, js, hx, cx), strict=True):
            values[piece] = part
        q, low, high = self._vectors(w, x0, s_ref, (dfc, gx, c))
        p_x, a_x = values[self._p_src], values[self._a_src]
        with solver_output_to_log():
            info, dw = self._solve(p_x, a_x, q, low, high)
        if dw is None:
            return self._reinitialise(w, x0, d, 0)
        solved = report(info, self._real_time)
        if not (solved.usable and np.all(np.isfinite(dw))):
            return self._reinitialise(w, x0, d, solved.iterations)
        guarded = not solved.exact
        w_new = self.simulate(w + dw, x0, d) if guarded else w + dw
        return SqpStep(
            w=w_new,
            solved=True,
            guarded=guarded,
            iteration_limited=solved.iteration_limited,
            time_limited=solved.time_limited,
            iterations=solved.iterations,
        )

    def _stage_data(self, w: np.ndarray, ref: np.ndarray, d: np.ndarray) -> list[np.ndarray]:
        """The stage Function's outputs ``(jx, js, defect, hx, gx, c, cx)`` at ``w`` (reused
        buffers)."""
        n_xs, n_s, _ = self.sizes
        n_x = self.n_x
        return self._stages(w[: n_xs - n_x], w[n_xs : n_xs + n_s], w[n_x:n_xs], ref.ravel(), d)

    def riccati_answer(self, w, x0, ref, s_ref, d) -> tuple[np.ndarray, np.ndarray] | None:
        """The Riccati route alone (no OSQP): ``(w_new, dw)`` when it gives the QP's
        solution at ``w``, else ``None`` (arguments as :meth:`step`)."""
        data = self._stage_data(w, ref, d)
        return self._unconstrained.solve(w, x0, np.ravel(s_ref), data)

    def _vectors(self, w, x0, s_ref, stage_vectors):
        """OSQP's ``q``, ``l`` and ``u`` at ``w`` from the stage vectors ``(defect, gx, c)``."""
        dfc, gx, c = stage_vectors
        n_xs, n_s, n_sig = self.sizes
        n_x, n_eq, n, horizon = self.n_x, self.n_eq, self.n, self.horizon
        s = w[n_xs : n_xs + n_s]
        sigma = w[n_xs + n_s :]
        q = self._q
        q[n_x:n_xs] = gx
        q[n_xs : n_xs + n_s] = self._input_weight * (s - s_ref.ravel())
        q[n_xs + n_s :] = self._slack_weight * sigma + self._slack_linear
        low, high = self._lower, self._upper
        low[:n_x] = x0 - w[:n_x]
        low[n_x:n_eq] = -dfc
        high[:n_eq] = low[:n_eq]
        n_c = self.n_c * horizon
        spread = np.repeat(sigma, self.n_c)
        upper, lower = slice(n_eq, n_eq + n_c), slice(n_eq + n_c, n_eq + 2 * n_c)
        low[upper], high[upper] = -_INFINITY, 1.0 - (c - spread)
        low[lower], high[lower] = -1.0 - (c + spread), _INFINITY
        bound = slice(n_eq + 2 * n_c, n_eq + 2 * n_c + n_sig)
        low[bound], high[bound] = -sigma, _INFINITY
        if self._voltage is not None:
            a_c, a_s, v_low, v_high = self._voltage
            rotor = w[: n_xs - n_x].reshape(horizon, n_x)[:, ROTOR_SPEEDS].ravel()
            volts = np.tile(a_c, horizon) * s + np.tile(a_s, horizon) * rotor
            rows = slice(bound.stop, bound.stop + n * horizon)
            low[rows], high[rows] = v_low - volts, v_high - volts
        low[self._v_rows :] = self._box[0] - s
        high[self._v_rows :] = self._box[1] - s
        return q, low, high

    def _solve(self, p_x, a_x, q, low, high):
        """Update OSQP's data and solve: ``(info, dw)``, ``dw`` None when an update failed
        (the last good matrices are then restored)."""
        core = self._core
        if core is None:  # pragma: no cover - other osqp versions
            self._solver.update(Px=p_x, Ax=a_x, q=q, l=low, u=high)
            result = self._solver.solve(raise_error=False)
            return result.info, result.x
        # The matrix update recomputes the scaling from all the data, q included: the
        # vectors go in first, so that the scaling does not see the previous step's q.
        if update_failed(core.update_data_vec(q=q, l=low, u=high)):
            return core.info, None
        if update_failed(core.update_data_mat(P_x=p_x, P_i=None, A_x=a_x, A_i=None)):
            core.update_data_mat(P_x=self._good[0], P_i=None, A_x=self._good[1], A_i=None)
            return core.info, None
        self._good = (p_x, a_x)
        # The warm start is set after the updates, unscaled: OSQP keeps its iterates in
        # the scaling of the old matrices, which every update_data_mat recomputes.
        core.warm_start(*self._warm)
        core.solve()
        x, y = core.solution.x, core.solution.y
        if x is not None and y is not None and np.all(np.isfinite(x)) and np.all(np.isfinite(y)):
            self._warm = (x.copy(), y.copy())
        return core.info, x

    def _reinitialise(self, w, x0, d, iterations: int) -> SqpStep:
        """The failure path: a forward simulation of ``w``'s inputs, a cold QP start."""
        self._warm = (np.zeros(sum(self.sizes)), self._y0)
        return SqpStep(
            w=self.simulate(w, x0, d),
            solved=False,
            guarded=False,
            iteration_limited=False,
            time_limited=False,
            iterations=iterations,
        )
