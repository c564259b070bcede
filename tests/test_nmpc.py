"""Nonlinear MPC: RTI against ipopt, agreement with the linear MPC near hover, tracking."""

import math

import numpy as np
import pytest
from test_lmpc import IDEAL, TILT_TOLERANCE, _step_flight, fly_local

import rotoropt
from rotoropt.mpc._config import MpcConfig
from rotoropt.mpc._linear import LinearMpc
from rotoropt.mpc._nonlinear import NonlinearMpc
from rotoropt.references._curves import circle

# Tight QP tolerance and no caps: these tests compare optimisation results, not timing.
_EXACT = {"tolerance": 1e-9, "max_iter": 100000}


@pytest.fixture(scope="module")
def crazyflie(models):
    return models("crazyflie")


def _state(scale=1.0):
    """A state off hover (at 1 m height) by ``scale`` times a fixed deviation."""
    x = np.zeros(12)
    x[0:3] = (0.02, -0.01, -0.005)
    x[3:6] = (0.01, 0.005, -0.005)
    x[6:9] = (0.003, -0.002, 0.04)
    x[9:12] = (0.01, -0.01, 0.005)
    x *= scale
    x[2] -= 1.0
    return x


def test_rti_iterated_converges_to_ipopt(crazyflie):
    """Gauss-Newton SQP steps at a fixed state reach ipopt's solution of the same NLP
    (a state whose plan keeps the rotors inside their box)."""
    config = MpcConfig(horizon=8, disturbance_time_constant=None, **_EXACT)
    rows = np.zeros((9, 11))
    rows[:, 2] = -1.0
    x = _state()
    rti = NonlinearMpc(crazyflie, config=config, compiled=False)
    ipopt = NonlinearMpc(crazyflie, config=config, solver="ipopt")
    ipopt.solve(x, rows)
    rti.solve(x, rows, iterations=30)
    states_rti, inputs_rti = rti.plan()
    states_ip, inputs_ip = ipopt.plan()
    # ipopt at tol 1e-10 and the QP at 1e-9: the Gauss-Newton fixed point equals the KKT
    # point of the least-squares NLP; 1e-6 covers both solvers' tolerances (the QP's are
    # on its Ruiz-scaled rows, so unscaled body rates of order 1 rad/s get 2e-6).
    np.testing.assert_allclose(inputs_rti, inputs_ip, rtol=0, atol=1e-6)
    np.testing.assert_allclose(states_rti, states_ip, rtol=0, atol=2e-6)


def test_short_horizon_matches_linear_mpc_near_hover(crazyflie):
    """Near hover the NMPC (nonlinear model, RK4) and the LMPC (linearisation, ZOH) plan
    the same first input; they differ at second order in the deviation."""
    config = MpcConfig(horizon=5, disturbance_time_constant=None, **_EXACT)
    rows = np.zeros((6, 11))
    x = _state(1e-2)
    x[2] += 1.0
    nmpc = NonlinearMpc(crazyflie, config=config, compiled=False)
    lmpc = LinearMpc(crazyflie, config=config)
    s_lin = lmpc.solve(x, rows).inputs[0]
    nmpc.solve(x, rows, iterations=10)
    s_nl = nmpc.plan()[1][0]
    # Second-order terms: |x|^2 ~ 1e-7 against |s| ~ 1e-3. RK4 against the exact ZOH:
    # the rotor lag decays by e^-3 within a step, and RK4's quadrature of that transient
    # (two substeps) is about 0.2 % off; 0.3 % of |s| covers both.
    assert np.max(np.abs(s_lin)) > 1e-4
    np.testing.assert_allclose(s_nl, s_lin, rtol=0, atol=3e-3 * np.max(np.abs(s_lin)))


def test_circle_tracking_crazyflie(crazyflie):
    """Radius 1 m, 0.2 Hz circle with RTI: position RMSE under 1 cm (issue 6 acceptance)."""
    reference = circle(1.0, 5.0, center=(0.0, 0.0, -1.0))
    mpc = NonlinearMpc(crazyflie, reference=reference, config=IDEAL)  # the plant's actuators
    x0 = np.zeros(12)
    x0[0], x0[2] = 1.0, -1.0
    states = fly_local(mpc, x0, 8.0)
    time = np.arange(len(states)) / mpc.rate
    error = np.linalg.norm(states[:, 0:3] - reference.sample(time).position, axis=1)
    assert math.sqrt(np.mean(error**2)) < 0.01
    assert mpc.statistics().failures == 0


@pytest.mark.parametrize("estimate", [True, False])
def test_offset_free_in_wind(models, estimate):
    """Hummingbird (drag) holding in a 5 m/s wind: with the disturbance estimate no
    offset is left; without it the drag pushes it about 13 cm downwind."""
    model = models("hummingbird")
    config = MpcConfig(horizon=10, disturbance_time_constant=0.1 if estimate else None)
    mpc = NonlinearMpc(model, config=config, compiled=False)
    x0 = np.zeros(12)
    x0[2] = -2.0
    row = np.zeros(11)
    row[2] = -2.0
    states = fly_local(mpc, x0, 6.0, reference_row=row, wind=(4.0, 3.0, 0.0))
    error = np.linalg.norm(states[-25:, 0:3] - row[0:3], axis=1)
    if estimate:
        # One QP per step at tolerance 1e-3 leaves a sub-millimetre wobble, no offset.
        assert np.max(error) < 2e-3
    else:
        assert np.min(error) > 0.05


def test_rejects_unknown_solver(crazyflie):
    with pytest.raises(ValueError, match="solver"):
        NonlinearMpc(crazyflie, solver="sqp")


def test_circle_through_fly(crazyflie):
    """The circle through rotoropt.fly with motor dynamics: RMSE under 1 cm."""
    reference = circle(1.0, 5.0, center=(0.0, 0.0, -1.0))
    result = rotoropt.fly(crazyflie, reference, controller=NonlinearMpc(crazyflie), duration=8.0)
    assert result.metrics().rmse < 0.01
    assert result.controller_info["failures"] == 0


@pytest.mark.parametrize("name", ["crazyflie", "hummingbird"])
def test_step_with_motor_dynamics(models, name):
    """2 m step through fly with motor dynamics: no divergence (it diverged at 0.13 s on
    the Crazyflie, 0.48 s on the hummingbird), settled, within the tilt soft limit, and
    no solver failure."""
    model = models(name)
    # No wall-time cap, so that the test does not depend on the machine's load.
    mpc = NonlinearMpc(model, config=MpcConfig())
    result = _step_flight(model, mpc, 3.0)
    assert result.metrics().settling_time < 2.0
    assert np.max(np.abs(result.state[:, 6:8])) < mpc.config.max_tilt + TILT_TOLERANCE
    assert result.position_error[-1] < 0.01
    assert result.controller_info["failures"] == 0


def test_failed_qp_falls_back_to_the_shifted_plan(crazyflie):
    """A non-finite linearisation (NaN state) is a recorded failure: the shifted previous
    plan is applied, never NaN."""
    mpc = NonlinearMpc(crazyflie, compiled=False)
    rows = np.zeros((21, 11))
    rows[:, 2] = -1.0
    omega = mpc.solve(_state(), rows)
    _, before = mpc.plan()
    bad = _state()
    bad[10] = np.nan
    omega = mpc.solve(bad, rows)
    assert np.all(np.isfinite(omega))
    assert mpc.statistics().failures == 1
    np.testing.assert_allclose(mpc.plan()[1][:-1], before[1:], rtol=0, atol=0)


def test_rti_qp_keeps_the_blocks_sparsity(crazyflie):
    """The stage blocks enter OSQP with their structural sparsity: the soft rows see only
    the attitude and velocity states, so the constraint matrix has far fewer entries
    than with dense blocks (the RTI-against-ipopt test checks the values)."""
    mpc = NonlinearMpc(crazyflie, compiled=False)
    qp, horizon, n_x, n = mpc._qp, mpc.config.horizon, mpc.n_states, mpc.n_rotors
    soft_rows, soft_cols = qp._block_patterns[3]
    assert set(soft_cols) <= {3, 4, 5, 6, 7}
    dense = horizon * (n_x * n_x + n_x * n + 2 * qp.n_c * n_x)
    assert qp._a_tags.nnz < dense


def test_inexact_steps_are_guarded(crazyflie):
    """An SQP step whose QP stopped at the iteration budget is not applied as a full
    step: its states are re-simulated from its inputs, so the plan satisfies the
    prediction model exactly (a full step from an inexact QP does not)."""
    mpc = NonlinearMpc(crazyflie, config=MpcConfig(max_iter=3))
    rows = np.zeros((21, 11))
    rows[:, 0], rows[:, 2] = 2.0, -1.0  # 2 m north of the vehicle: far from any answer
    mpc.solve(_state(), rows)
    stats = mpc.statistics()
    assert stats.guarded == stats.iteration_limited == 1 and stats.reinitialised == 0
    states, inputs = mpc.plan()
    d = mpc.disturbance
    for k in range(mpc.config.horizon):
        # Round-off only: the rollout is the same step Function, mapaccum'd.
        predicted = np.asarray(mpc.step(states[k], inputs[k], d)).ravel()
        np.testing.assert_allclose(states[k + 1], predicted, rtol=0, atol=1e-9)


def test_guarded_steps_fly_a_small_budget(crazyflie):
    """A budget of 8 ADMM iterations stops most QPs that OSQP solves on a 2 m step (the old
    2 ms wall-clock cap left 5-6 under load; the steps with no active row take the exact
    Riccati answer instead). Guarded, the step settles within the tilt limit; applied as
    full SQP steps the same flight diverged at 2.0 s (measured when this test was written)."""
    mpc = NonlinearMpc(crazyflie, config=MpcConfig(max_iter=8))
    result = _step_flight(crazyflie, mpc, 3.0)
    stats = mpc.statistics()
    assert stats.guarded > (stats.steps - mpc.unconstrained_steps) / 2
    assert stats.reinitialised == 0
    assert result.metrics().settling_time < 2.0
    assert np.max(np.abs(result.state[:, 6:8])) < mpc.config.max_tilt + TILT_TOLERANCE


def test_a_rejected_matrix_update_reinitialises_the_plan(crazyflie):
    """A linearisation OSQP rejects (its KKT matrix not quasi-definite) is counted, the
    solver's last good matrices are restored and the plan re-initialised by a forward
    simulation; the next step solves normally and nothing is printed (OSQP on every step:
    the Riccati answer does not use the poisoned blocks)."""
    mpc = NonlinearMpc(crazyflie, compiled=False, riccati=False)
    rows = np.zeros((21, 11))
    rows[:, 2] = -1.0
    mpc.solve(_state(), rows)
    qp, real_stages = mpc._qp, mpc._qp._stages

    def poisoned(*args):
        out = [np.array(v, copy=True) for v in real_stages(*args)]
        out[3][:] = -1e30  # Hessian blocks: P no longer positive semi-definite
        return out

    qp._stages = poisoned
    omega = mpc.solve(_state(), rows)
    assert np.all(np.isfinite(omega))
    assert mpc.statistics().reinitialised == 1
    qp._stages = real_stages
    mpc.solve(_state(), rows)
    assert mpc.statistics().reinitialised == 1 and mpc.statistics().failures == 1
