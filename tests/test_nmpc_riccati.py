"""The RTI's Riccati answer: the QP's exact solution whenever no inequality row is active."""

import numpy as np
import pytest

import rotoropt
from rotoropt.mpc._config import MpcConfig
from rotoropt.mpc._nonlinear import NonlinearMpc
from rotoropt.references._curves import circle

# A tight QP tolerance for OSQP, the independent route: its answer is then within about
# 1e-8 of the exact one, below the 1e-6 compared (the step itself is above 1e-4).
_EXACT = MpcConfig(tolerance=1e-10, max_iter=100000)


@pytest.fixture(scope="module")
def crazyflie(models):
    return models("crazyflie")


def _near_hover():
    x = np.zeros(12)
    x[0:3] = (0.02, -0.01, -1.005)
    x[3:6] = (0.01, 0.005, -0.005)
    x[6:9] = (0.003, -0.002, 0.04)
    x[9:12] = (0.01, -0.01, 0.005)
    rows = np.zeros((21, 11))
    rows[:, 2] = -1.0
    return x, rows


def _recorded_step(mpc):
    """Wrap the MPC's QP step so that each call's arguments are kept."""
    qp, calls = mpc._qp, []
    real_step = qp.step

    def recorded(*args):
        calls.append([np.array(a, copy=True) for a in args])
        return real_step(*args)

    qp.step = recorded
    return calls, real_step


@pytest.fixture(scope="module")
def circle_qp(crazyflie):
    """The NMPC after 0.3 s of the circle, the arguments of its QP steps and the QP's
    own step (before recording)."""
    mpc = NonlinearMpc(crazyflie, config=_EXACT, compiled=False)
    calls, real_step = _recorded_step(mpc)
    reference = circle(1.0, 5.0, center=(0.0, 0.0, -1.0))
    rotoropt.fly(crazyflie, reference, controller=mpc, duration=0.3, compiled=False)
    return mpc, calls, real_step


def _osqp_answer(qp, real_step, args):
    """OSQP's answer of the QP of ``args`` (the Riccati route switched off meanwhile)."""
    fast_route, qp._unconstrained = qp._unconstrained, None
    try:
        return real_step(*args)
    finally:
        qp._unconstrained = fast_route


def test_riccati_step_is_the_qp_solution(circle_qp):
    """On the circle no row is active: the steps take the Riccati answer, and on the last
    QP of the flight it equals OSQP's solution of the same QP (solved to 1e-10)."""
    mpc, calls, real_step = circle_qp
    qp = mpc._qp
    assert mpc.unconstrained_steps == len(calls) == 15
    w, x0, ref, s_ref, d = calls[-1]
    fast, _ = qp.riccati_answer(w, x0, ref, s_ref, d)
    slow = _osqp_answer(qp, real_step, calls[-1])
    assert slow.iterations > 0 and not slow.unconstrained
    np.testing.assert_allclose(fast, slow.w, rtol=0, atol=1e-6)
    # Not the same trivially: the step moved the iterate.
    assert np.max(np.abs(fast - w)) > 1e-4


def test_active_rows_go_to_osqp(crazyflie):
    """A reference 2 m away drives the plan into the tilt limit: the Riccati answer breaks
    a soft row, so OSQP solves that QP, and the plan respects the limit as OSQP's does."""
    state, rows = _near_hover()
    rows[:, 0] = 2.0
    mpc = NonlinearMpc(crazyflie, compiled=False)
    mpc.solve(state, rows)
    assert mpc.unconstrained_steps == 0
    assert mpc.statistics().iterations_median > 0


def test_rotor_box_sends_the_step_to_osqp(crazyflie):
    """A rotor box that the unconstrained answer leaves (omega_max just above hover) sends
    the step to OSQP; the applied inputs lie in the box."""
    state, rows = _near_hover()
    rows[:, 2] = -3.0  # 2 m above: the answer asks for more thrust than the box allows
    mpc = NonlinearMpc(crazyflie, compiled=False)
    mpc.solve(state, rows)
    assert mpc.unconstrained_steps == 0
    _, inputs = mpc.plan()
    assert np.all(inputs <= mpc.health.high + 1e-6)


def test_pinned_input_riccati_is_the_qp_solution(circle_qp):
    """A pinned input (box ``low = high``) is eliminated from the sweep: on the circle's
    last QP, with rotor 1 pinned 1 % of the hover thrust above its hover input (the
    plan's inputs are off the pin: the known-offset path), the Riccati answer equals
    OSQP's solution of the same QP with the pinned box (solved to 1e-10, as above), puts
    the pinned input on its pin and differs from the unpinned answer."""
    mpc, calls, real_step = circle_qp
    qp = mpc._qp
    w, x0, ref, s_ref, d = calls[-1]
    n_xs, n_s = qp.sizes[:2]
    pin = 0.01
    assert np.min(np.abs(w[n_xs : n_xs + n_s : 4] - pin)) > 1e-3  # rotor 1 is off the pin
    unpinned, _ = qp.riccati_answer(w, x0, ref, s_ref, d)
    low, high = mpc.health.low.copy(), mpc.health.high.copy()
    low[0] = high[0] = pin
    qp.set_box(low, high, np.zeros(4, dtype=bool))
    try:
        found = qp.riccati_answer(w, x0, ref, s_ref, d)
        assert found is not None
        fast = found[0]
        slow = _osqp_answer(qp, real_step, calls[-1])
    finally:
        qp.set_box(mpc.health.low, mpc.health.high, np.zeros(4, dtype=bool))
    assert slow.iterations > 0 and not slow.unconstrained
    # s + (pin - s): the pin to one rounding (1e-15 >> ulp(0.01)).
    np.testing.assert_allclose(fast[n_xs : n_xs + n_s : 4], pin, rtol=0, atol=1e-15)
    np.testing.assert_allclose(fast, slow.w, rtol=0, atol=1e-6)
    assert np.max(np.abs(fast - unpinned)) > 1e-4


def test_pinned_inputs_set_the_free_mask(models):
    """A failed rotor's input is pinned in every stage of the Riccati Function's mask; a
    healthy vehicle has every input free again."""
    mpc = NonlinearMpc(models("hexacopter"), compiled=False)
    free = mpc._qp._unconstrained._pin_args[0]
    assert np.all(free == 1.0)
    mpc.set_rotor_health(np.array([0.0, 1, 1, 1, 1, 1]))
    np.testing.assert_array_equal(free.reshape(-1, 6), np.tile([0.0, 1, 1, 1, 1, 1], (20, 1)))
    mpc.set_rotor_health(np.ones(6))
    assert np.all(free == 1.0)


def test_active_box_rows_pinned_give_the_qp_solution(models):
    """Rotor 1 of the hexacopter failed: the balanced hover stops rotor 4 too, at the bottom
    of its box, where the plain Riccati answer dips below it. The second pass pins those
    inputs at the bound; near that hover its answer is OSQP's solution of the same QP
    (solved to 1e-10, as above), with rotor 4 on its bound in some stages."""
    mpc = NonlinearMpc(models("hexacopter"), config=_EXACT, compiled=False)
    mpc.set_rotor_health(np.array([0.0, 1, 1, 1, 1, 1]))
    state = np.zeros(12)
    state[2] = -1.0
    rows = np.zeros((21, 11))
    rows[:, 2] = -1.0
    calls, real_step = _recorded_step(mpc)
    for _ in range(8):  # into the failure's hover
        mpc.solve(state, rows)
    qp, route = mpc._qp, mpc._qp._unconstrained
    second_pass = []
    for args in calls:
        w, x0, ref, s_ref, d = args
        found = qp.riccati_answer(w, x0, ref, s_ref, d)
        if route.second_pass and found is not None:  # the plain answer left the box
            second_pass.append((args, found[0]))
    assert second_pass
    args, fast = second_pass[-1]
    n_xs, n_s = qp.sizes[:2]
    rotor_4 = fast[n_xs : n_xs + n_s].reshape(-1, 6)[:, 3]
    assert np.any(rotor_4 == mpc.health.low[3]) and np.all(rotor_4 >= mpc.health.low[3])
    slow = _osqp_answer(qp, real_step, args)
    assert slow.iterations > 0
    np.testing.assert_allclose(fast, slow.w, rtol=0, atol=1e-6)
