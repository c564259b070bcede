"""The linear MPC's QP: the shifted warm start and the pruned constraint rows."""

import math

import numpy as np
import scipy.sparse as sp

from rotoropt.model import ROTOR_SPEEDS
from rotoropt.mpc import LinearMpc, MpcConfig
from rotoropt.mpc._condense import sparsify
from rotoropt.mpc._qp import _shift

# Tight tolerance, no caps: the comparisons are between QP optima, not real-time iterates.
_EXACT = {"tolerance": 1e-9, "max_iter": 200000}


def test_pruned_rows_give_the_full_rows_solution(models):
    """A 1 m error with a 15 deg tilt limit (soft rows, voltage rows or the rotor box
    active): the QP with the pruned rows has the optimum of the QP with every entry."""
    config = MpcConfig(max_tilt=math.radians(15), disturbance_time_constant=None, **_EXACT)
    mpc = LinearMpc(models("crazyflie"), config=config, compiled=False)
    x = np.zeros(12)
    x[0:3] = (1.0, -0.5, 0.3)
    step = mpc.solve(x, np.zeros((config.horizon + 1, 11)))
    assert step.status == "solved"
    qp = mpc._osqp
    # The limits bind: the plan uses slack or reaches a voltage row or the rotor box.
    assert np.max(step.slack) > 1e-3 or step.iterations > 100
    full = np.vstack([mpc.qp.soft, mpc.qp.voltage])
    n_u, n_c, n_s, n_v = qp.sizes
    kept = qp.matrix.toarray()
    pruned = np.vstack([kept[:n_c, :n_u], kept[2 * n_c + n_s : 2 * n_c + n_s + n_v, :n_u]])
    # Dropped entries are below 1e-9 of their row's largest.
    scale = np.max(np.abs(full), axis=1, keepdims=True)
    assert np.all(np.abs(full - pruned) <= 1e-9 * scale)
    assert sp.csc_matrix(pruned).nnz < sp.csc_matrix(full).nnz
    # The full rows move the planned row values by at most 1e-9 relative times the
    # plan's size (|S| <= 2): far below the solver tolerance, so the plan is optimal for
    # both QPs up to it.
    s = step.inputs.ravel()
    assert np.max(np.abs((full - pruned) @ s) / scale.ravel()) < 1e-9 * 2 * len(s)


def test_shift_moves_blocks_forward_and_repeats_the_last():
    np.testing.assert_array_equal(_shift(10, 2, 3), [12, 13, 14, 15, 14, 15])
    np.testing.assert_array_equal(_shift(0, 3, 1), [0, 1, 2])


def test_warm_start_is_the_shifted_answer(models):
    """After a solve the next warm start is the answer one step on (primal and dual);
    a failed solve (NaN data) restarts cold."""
    mpc = LinearMpc(models("crazyflie"), compiled=False)
    x = np.zeros(12)
    x[0] = 0.2
    mpc.solve(x, np.zeros((21, 11)))
    qp = mpc._osqp
    solution = qp._core.solution
    n_u, n_c, n_s, n_v = qp.sizes
    warm_x, warm_y = qp._warm
    np.testing.assert_array_equal(warm_x[: n_u - 4], solution.x[4:n_u])
    np.testing.assert_array_equal(warm_x[n_u - 4 : n_u], solution.x[n_u - 4 : n_u])
    np.testing.assert_array_equal(warm_x[n_u:-1], solution.x[n_u + 1 :])
    # Soft rows: seven per step.
    np.testing.assert_array_equal(warm_y[: n_c - 7], solution.y[7:n_c])
    # Box rows (last): four per step.
    np.testing.assert_array_equal(warm_y[-n_u:-4], solution.y[-n_u + 4 :])
    bad = x.copy()
    bad[3] = np.nan
    step = mpc.solve(bad, np.zeros((21, 11)))
    assert step.failed
    np.testing.assert_array_equal(qp._warm[0], 0.0)


def test_shifted_warm_start_changes_no_optimum(models):
    """A step solved after another (shifted warm start) and from a cold start reach the
    same optimum at tight tolerance."""
    config = MpcConfig(disturbance_time_constant=None, **_EXACT)
    model = models("crazyflie")
    warm, cold = (LinearMpc(model, config=config, compiled=False) for _ in range(2))
    # With measured rotor speeds (12 + 4 states) both start from the same rotor states.
    x = np.concatenate([np.zeros(12), warm.hover.omega_hover])
    x[0:3] = (0.05, -0.03, 0.02)
    rows = np.zeros((config.horizon + 1, 11))
    warm.solve(x, rows)
    x[0] = 0.04
    a, b = warm.solve(x, rows), cold.solve(x, rows)
    # Plans of size ~0.05 at tolerance 1e-9; ADMM's residual test bounds the distance to
    # the optimum only loosely (gradient entries ~1e2 scale the dual tolerance): 1e-6.
    np.testing.assert_allclose(a.inputs, b.inputs, rtol=0, atol=1e-6)


def test_sparsify_drops_entries_relative_to_their_row():
    m = np.array([[1.0, 1e-10, 0.5], [1e-3, 1e-13, 0.0]])
    np.testing.assert_array_equal(sparsify(m, 1e-9).toarray(), [[1.0, 0, 0.5], [1e-3, 0, 0]])
    whole = sparsify(m, 1e-4, rows=False).toarray()
    np.testing.assert_array_equal(whole, [[1.0, 0, 0.5], [1e-3, 0, 0]])
    assert sparsify(np.zeros((0, 3)), 1e-9).shape == (0, 3)


def test_condensed_qp_is_the_cost_and_rows_of_the_predicted_states(models):
    """``LinearMpc.qp`` against the state-space route: for a random plan and step vector
    the predicted states ``X = Phi x0 + Gamma S + Psi d`` give the cost change, the soft
    rows ``c_j x_k / limit_j`` and the voltage rows ``a_c s_c,k + a_s s_k`` that the
    condensed matrices give (round-off only: 1e-9 relative)."""
    mpc = LinearMpc(models("crazyflie"), compiled=False)
    qp, horizon, n, nx = mpc.qp, mpc.config.horizon, mpc.n_rotors, mpc.n_states
    assert qp.horizon == horizon
    assert qp.hessian.shape == (n * horizon,) * 2 and qp.gamma.shape == (nx * horizon, n * horizon)
    rng = np.random.default_rng(3)
    z = rng.normal(size=qp.gradient.shape[1])
    x0, d, x_ref, s_ref = qp.split(z)
    assert x0.shape == (nx,) and d.shape == (6,)
    assert x_ref.shape == (horizon, nx) and s_ref.shape == (horizon, n)
    plan = rng.normal(scale=0.1, size=n * horizon)

    def cost(s):
        x = (qp.phi @ x0 + qp.gamma @ s + qp.psi @ d).reshape(horizon, nx) - x_ref
        weights = [qp.stage_weight] * (horizon - 1) + [qp.terminal_weight]
        u = s.reshape(horizon, n) - s_ref
        return 0.5 * sum(e @ w @ e for e, w in zip(x, weights, strict=True)) + 0.5 * np.sum(
            u @ qp.input_weight * u
        )

    condensed = 0.5 * plan @ qp.hessian @ plan + (qp.gradient @ z) @ plan
    np.testing.assert_allclose(cost(plan) - cost(np.zeros_like(plan)), condensed, rtol=1e-9)
    states = (qp.phi @ x0 + qp.gamma @ plan + qp.psi @ d).reshape(horizon, nx)
    values = np.concatenate([qp.soft, qp.voltage]) @ plan + qp.free @ z[: nx + 6]
    n_c = len(qp.soft)
    soft = (states @ qp.soft_matrix.T / qp.soft_limits).ravel()
    np.testing.assert_allclose(values[:n_c], soft, rtol=1e-9, atol=1e-9 * np.max(np.abs(soft)))
    a_c, a_s = qp.voltage_slopes
    rotors = np.vstack([x0[ROTOR_SPEEDS], states[:-1, ROTOR_SPEEDS]])
    volts = (a_c * plan.reshape(horizon, n) + a_s * rotors).ravel()
    np.testing.assert_allclose(values[n_c:], volts, rtol=1e-9, atol=1e-9 * np.max(np.abs(volts)))
