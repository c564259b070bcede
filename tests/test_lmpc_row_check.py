"""The linear MPC's QP routes: the unconstrained answer with a row check, OSQP, and the
sparse (non-condensed) formulation of the benchmark's baseline."""

import math

import numpy as np

from benchmarks.mpc_baselines import SparseOsqpMpc
from rotoropt.mpc import LinearMpc, MpcConfig

# Tight tolerance, no caps: the comparisons are between QP optima, not real-time iterates.
_EXACT = {"tolerance": 1e-9, "max_iter": 200000, "disturbance_time_constant": None}


def _state(mpc, offset):
    x = np.concatenate([np.zeros(12), mpc.hover.omega_hover])
    x[0:3] = offset
    return x


def test_unconstrained_answer_is_the_qps_optimum(models):
    """1 cm from the reference nothing is active (at 5 cm from rest the first commands
    already reach the speed loop's voltage rows): the row-check route returns without
    OSQP (0 iterations) the plan OSQP reaches at tolerance 1e-9, to 1e-7 (ADMM's
    residual test bounds the distance to the optimum only loosely; plans ~0.02)."""
    config = MpcConfig(**_EXACT)
    model = models("crazyflie")
    auto = LinearMpc(model, config=config, compiled=False)
    osqp = LinearMpc(model, config=config, compiled=False, solver="osqp")
    rows = np.zeros((config.horizon + 1, 11))
    x = _state(auto, (0.01, -0.005, 0.004))
    a, b = auto.solve(x, rows), osqp.solve(x, rows)
    assert a.iterations == 0 and b.iterations > 0
    assert a.status == b.status == "solved"
    np.testing.assert_allclose(a.inputs, b.inputs, rtol=0, atol=1e-7)
    np.testing.assert_array_equal(a.slack, 0.0)
    assert a.slack.shape == (config.horizon, 7)
    # Exact steps skip the slack product (one shared read-only zero sigma); each step's
    # slack is still its own array: writing one leaves the next exact step's at zero.
    a.slack[:] = 1.0
    again = auto.solve(x, rows)
    assert again.iterations == 0 and not again.slack.any()


def test_an_active_row_goes_to_osqp(models):
    """1 m off with a 15 deg tilt limit the unconstrained plan breaks soft rows: the auto
    route hands the step to OSQP and gets OSQP's own answer, bit for bit (the same cold
    start); the unconstrained plan would have tilted past the limit."""
    config = MpcConfig(max_tilt=math.radians(15), **_EXACT)
    model = models("crazyflie")
    auto = LinearMpc(model, config=config, compiled=False)
    osqp = LinearMpc(model, config=config, compiled=False, solver="osqp")
    rows = np.zeros((config.horizon + 1, 11))
    x = _state(auto, (1.0, -0.5, 0.3))
    a, b = auto.solve(x, rows), osqp.solve(x, rows)
    assert a.iterations > 0
    np.testing.assert_array_equal(a.inputs, b.inputs)
    assert np.max(a.slack) > 1e-3  # the limit binds


def test_sparse_formulation_has_the_condensed_optimum(models):
    """An independent route to the same QP: states as variables, the dynamics as
    equality rows (the benchmark's sparse-OSQP baseline), at tolerance 1e-9, near hover
    and with the 15 deg limit active. The plans agree to 1e-5 (both ADMM at 1e-9 with
    gradients ~1e2; the condensed one near hover is the exact unconstrained answer)."""
    model = models("crazyflie")
    rows = np.zeros((21, 11))
    for tilt, offset in ((35.0, (0.01, -0.005, 0.004)), (15.0, (1.0, -0.5, 0.3))):
        config = MpcConfig(max_tilt=math.radians(tilt), **_EXACT)
        condensed = LinearMpc(model, config=config, compiled=False)
        sparse = SparseOsqpMpc(model, config=config, compiled=False)
        x = _state(condensed, offset)
        a, b = condensed.solve(x, rows), sparse.solve(x, rows)
        assert b.status == "solved"
        np.testing.assert_allclose(a.inputs, b.inputs, rtol=0, atol=1e-5)
