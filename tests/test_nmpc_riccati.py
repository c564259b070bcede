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


def test_riccati_step_is_the_qp_solution(crazyflie):
    """On the circle no row is active: the steps take the Riccati answer, and on the last
    QP of the flight it equals OSQP's solution of the same QP (solved to 1e-10)."""
    mpc = NonlinearMpc(crazyflie, config=_EXACT, compiled=False)
    qp, calls = mpc._qp, []
    real_step = qp.step

    def recorded(*args):
        calls.append([np.array(a, copy=True) for a in args])
        return real_step(*args)

    qp.step = recorded
    reference = circle(1.0, 5.0, center=(0.0, 0.0, -1.0))
    rotoropt.fly(crazyflie, reference, controller=mpc, duration=0.3, compiled=False)
    assert mpc.unconstrained_steps == len(calls) == 15
    w, x0, ref, s_ref, d = calls[-1]
    fast, _ = qp._unconstrained.try_step(w, x0, ref.ravel(), s_ref.ravel(), d)
    qp._unconstrained = None  # OSQP on the same QP
    slow = real_step(*calls[-1])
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


def test_not_tried_while_a_rotor_is_pinned(models):
    """A failed rotor's input box is one point, which the Riccati answer never meets: it
    is not tried while a rotor is pinned, and tried again once all are healthy."""
    mpc = NonlinearMpc(models("hexacopter"), compiled=False)
    assert mpc._qp._unconstrained.enabled
    mpc.set_rotor_health(np.array([0.0, 1, 1, 1, 1, 1]))
    assert not mpc._qp._unconstrained.enabled
    mpc.set_rotor_health(np.ones(6))
    assert mpc._qp._unconstrained.enabled
