"""The linear MPC linearised along its previous plan (issue #11, point 4)."""

import hashlib
import os
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest

import rotoropt
from rotoropt.mpc import LinearMpc, MpcConfig
from rotoropt.mpc._ltv import condense_ltv, heading_step, stage_function


@pytest.fixture(scope="module")
def crazyflie(models):
    return models("crazyflie")


def _steady_rmse(result, after: float) -> float:
    keep = result.time >= after
    error = result.state[keep, 0:3] - result.reference[keep, 0:3]
    return float(np.sqrt(np.mean(np.sum(error**2, axis=1))))


def test_bad_options_are_named(crazyflie):
    with pytest.raises(ValueError, match="linearisation = 'tangent'"):
        LinearMpc(crazyflie, linearisation="tangent")
    with pytest.raises(ValueError, match="solver = 'qpoases'"):
        LinearMpc(crazyflie, solver="qpoases")


@pytest.mark.parametrize("lag", [True, False])
def test_stage_jacobians_at_hover_are_the_hover_model(crazyflie, lag):
    """An independent route: the LTV's step (RK4 of Model.dynamics with the exact lag, in
    heading coordinates) and its CasADi Jacobians at hover against the hover model
    (python-control's zero-order hold of rotoropt.linearize). Hover is a fixed point;
    the matrices agree to RK4's error over one 20 ms step: measured 1.7e-3 of the largest
    entry, in the yaw rate's response to the rotor states through the spin-up reaction,
    whose lag transient RK4 with two substeps integrates to 0.2 % (LAG_SUBSTEPS); 3e-3."""
    mpc = LinearMpc(crazyflie, config=MpcConfig(actuator_lag=lag), compiled=False)
    hover = mpc.hover
    stage = stage_function(heading_step(crazyflie, hover, mpc.config.dt))
    moved, a, b = (np.asarray(v) for v in stage(np.zeros(hover.n_states), np.zeros(4), 0))
    np.testing.assert_allclose(moved.ravel(), 0.0, atol=1e-12)
    for mine, theirs in ((a, hover.a), (b, hover.b)):
        scale = np.max(np.abs(theirs))
        assert np.max(np.abs(mine - theirs)) < 3e-3 * scale


def test_condensing_is_the_time_varying_recursion():
    """Gamma applied to random input deviations equals stepping dx_{k+1} = A_k dx_k +
    B_k du_k from dx_0 = 0 (exact up to rounding)."""
    rng = np.random.default_rng(3)
    horizon, nx, n = 6, 5, 2
    a, b = rng.normal(size=(horizon, nx, nx)), rng.normal(size=(horizon, nx, n))
    du = rng.normal(size=(horizon, n))
    dx, states = np.zeros(nx), []
    for k in range(horizon):
        dx = a[k] @ dx + b[k] @ du[k]
        states.append(dx)
    gamma = condense_ltv(a, b).reshape(horizon * nx, horizon * n)
    np.testing.assert_allclose(gamma @ du.ravel(), np.concatenate(states), rtol=1e-12, atol=1e-12)


def test_ltv_tracks_the_fast_circle_markedly_better(crazyflie):
    """The fast circle (r = 1 m in 2.6 s, 31 deg of tilt, the study's case): the hover
    model's error there is several m/s^2, which only the lagging disturbance estimate
    carries; linearised along the plan the MPC tracks more than three times as well
    after the first lap (measured 19.1 against 2.6 mm over 7.8 s; the bound 0.3 leaves
    room for the shorter flight here)."""
    reference = rotoropt.references.circle(1.0, 2.6, center=(0.0, 0.0, -1.0))
    rmse = {}
    for mode in ("hover", "plan"):
        mpc = LinearMpc(crazyflie, reference=reference, linearisation=mode)
        flight = rotoropt.fly(crazyflie, reference, controller=mpc, duration=5.2)
        rmse[mode] = _steady_rmse(flight, 2.6)
        assert mpc.statistics().failures == 0
    assert rmse["plan"] < 0.3 * rmse["hover"]


def test_ltv_and_hover_agree_on_hover_hold(crazyflie):
    """Holding a point 0.1 m away, near hover where the hover linearisation is the plan's:
    both MPCs fly the same path to 2 % of the offset (measured 0.3 %: what the model
    adds beyond the linearisation over a 0.1 m move)."""
    reference = rotoropt.references.hold((0.1, 0.0, -1.0))
    x0 = np.zeros(12)
    x0[2] = -1.0
    paths = []
    for mode in ("hover", "plan"):
        mpc = LinearMpc(crazyflie, reference=reference, linearisation=mode)
        flight = rotoropt.fly(crazyflie, reference, controller=mpc, duration=1.5, x0=x0)
        paths.append(flight.state[:, 0:3])
    assert np.max(np.abs(paths[0] - paths[1])) < 0.02 * 0.1
    # And both reach the point (settled within 1 cm after 1.5 s).
    assert np.max(np.abs(paths[1][-1] - (0.1, 0.0, -1.0))) < 1e-2


def test_ltv_flights_are_deterministic(crazyflie):
    """A reused (reset) controller and a new one fly the LTV flight bit for bit."""
    reference = rotoropt.references.circle(1.0, 2.6, center=(0.0, 0.0, -1.0))
    digests = []
    first = LinearMpc(crazyflie, reference=reference, linearisation="plan")
    for mpc in (first, first, LinearMpc(crazyflie, reference=reference, linearisation="plan")):
        flight = rotoropt.fly(crazyflie, reference, controller=mpc, duration=0.6)
        digests.append(hashlib.sha256(np.ascontiguousarray(flight.state).tobytes()).hexdigest())
    assert digests[0] == digests[1] == digests[2]


def test_ltv_prediction_is_the_models_simulation_of_the_plan(crazyflie):
    """The last plan's predicted states (the LTV model) against a forward simulation of
    its inputs with the model's own step, after 1 s of the fast circle: equal to first
    order in the plan's change from the shifted previous one (measured 5e-8 m over the
    0.4 s horizon; the hover model's prediction of the same inputs is off by 14 mm, so
    the bounds 1e-6 and 1e-3 m separate the two)."""
    reference = rotoropt.references.circle(1.0, 2.6, center=(0.0, 0.0, -1.0))
    mpc = LinearMpc(crazyflie, reference=reference, linearisation="plan")
    rotoropt.fly(crazyflie, reference, controller=mpc, duration=1.0)
    step = mpc.last_step
    predicted = mpc.prediction(step)
    simulate = heading_step(crazyflie, mpc.hover, mpc.config.dt)
    state, simulated = ca.DM(step.x0), []
    for command in step.inputs:
        state = simulate(state, command, step.disturbance)
        simulated.append(np.asarray(state).ravel())
    simulated = np.array(simulated)[:, 0:3]
    gap = np.max(np.abs(predicted[:, 0:3] - simulated))
    qp = mpc.qp
    free = qp.phi @ step.x0 + qp.psi @ step.disturbance
    hover = (free + qp.gamma @ step.inputs.ravel()).reshape(predicted.shape)
    hover_gap = np.max(np.abs(hover[:, 0:3] - simulated))
    assert gap < 1e-6 and hover_gap > 1e-3


_LTV_FLIGHT = """
import hashlib
import os
import subprocess
import sys
import numpy as np
import rotoropt
from rotoropt.mpc import LinearMpc
model = rotoropt.Model(rotoropt.load_vehicle("crazyflie"))
reference = rotoropt.references.circle(1.0, 2.6)
mpc = LinearMpc(model, reference=reference, linearisation="plan")
flight = rotoropt.fly(model, reference, controller=mpc, duration=0.4)
print(hashlib.sha256(np.ascontiguousarray(flight.state).tobytes()).hexdigest())
"""


def test_ltv_flight_identical_under_load_and_with_one_blas_thread():
    """As tests/test_mpc_determinism.py for the default MPCs: the LTV flight (its Hessian
    is a BLAS product every step) with two CPU hogs and the default BLAS threads, and in
    a quiet child with one BLAS thread, bit for bit."""
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    try:
        loaded = subprocess.run(
            [sys.executable, "-c", _LTV_FLIGHT], capture_output=True, text=True, check=True
        ).stdout
    finally:
        for hog in hogs:
            hog.kill()
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    quiet = subprocess.run(
        [sys.executable, "-c", _LTV_FLIGHT], capture_output=True, text=True, check=True, env=env
    ).stdout
    assert len(loaded.strip()) == 64 and loaded == quiet
