"""Linear MPC: LQR equivalence, constraints in closed loop, offset-free tracking."""

import json
import math

import casadi as ca
import numpy as np
import pytest
import scipy.linalg

import rotoropt
from rotoropt.mpc import LinearMpc, MpcConfig
from rotoropt.physics._frames import rotation_inertial_from_body
from rotoropt.references._curves import circle

# Steps per control period of the local test plant (RK4 at 2 ms inside a 20 ms period).
_SUBSTEPS = 10


# The local plant's rotors jump to the command (ideal actuators). With rotor inertia the
# MPCs' default lag model predicts the spin-up reaction of rotors that accelerate over
# tau_cl, a yaw torque this plant never produces: on the Crazyflie (its J an effective
# inertia ~10x the physical one) about 30x its propeller yaw authority, and on this plant
# its yaw runs away within seconds (circle RMSE 1.2 m, |r| 34 rad/s). The tracking and yaw
# tests on it therefore use the ideal-actuator model (RMSE 0.4 mm); the default lag model
# is checked against fly's motor plant (test_circle_through_fly, the step tests).
IDEAL = MpcConfig(actuator_lag=False)


def plant_step(model, dt, *, mass_scale=1.0):
    """Plant: RK4 of Model.dynamics_param over one control period, with wind and parameters
    (ideal actuators: the rotor speeds are the held command)."""
    p = np.array(model.parameters.values, dtype=float)
    p[model.parameters.index("mass")] *= mass_scale
    step = rotoropt.model.explicit_rk_step(model.dynamics_param, dt, substeps=_SUBSTEPS)
    return lambda x, omega, wind: np.asarray(step(x, omega, wind, p), dtype=float).ravel()


def fly_local(mpc, x0, duration, *, reference_row=None, wind=(0, 0, 0), mass_scale=1.0, log=None):
    """A plain closed loop (zero-order hold at the MPC rate); returns states (K + 1, 12)."""
    dt = 1.0 / mpc.rate
    step = plant_step(mpc.model, dt, mass_scale=mass_scale)
    row = np.zeros(11) if reference_row is None else np.asarray(reference_row, float)
    x, states = np.asarray(x0, float), [np.asarray(x0, float)]
    mpc.reset()
    for k in range(int(round(duration / dt))):
        omega = mpc(k * dt, x, row)
        if log is not None:
            log.append((x.copy(), omega, getattr(mpc, "last_step", None)))
        x = step(x, omega, np.asarray(wind, float))
        states.append(x)
    return np.array(states)


@pytest.fixture(scope="module")
def crazyflie(models):
    return models("crazyflie")


def test_unconstrained_solution_is_the_lqr(crazyflie):
    """With limits far away and a hold reference, the first MPC input is -K e (dlqr)."""
    # Tight solver tolerance and no caps: the comparison is against the exact QP optimum.
    config = MpcConfig(
        tolerance=1e-10,
        max_iter=200000,
        max_tilt=1.5,
        max_speed=1e3,
        max_vertical_speed=1e3,
        disturbance_time_constant=None,
    )
    mpc = LinearMpc(crazyflie, config=config)
    hover = mpc.hover
    # The model has the 12 + 4 states of the speed-loop lag; the rotor states carry no
    # stage weight (their cost is the input's).
    q = scipy.linalg.block_diag(config.weights.state_matrix(), np.zeros((4, 4)))
    r = config.weights.input * np.eye(4)
    p_dare = scipy.linalg.solve_discrete_are(hover.a, hover.b, q, r)
    gain = np.linalg.solve(r + hover.b.T @ p_dare @ hover.b, hover.b.T @ p_dare @ hover.a)
    # Small state (inputs stay inside the rotor box), with tilt and a yaw.
    # Small enough that the commands also keep the speed loop's voltage inside its range
    # (the hard voltage rows allow about +0.08 on s_c from hover on the Crazyflie).
    x = np.array([0.03, -0.02, 0.01, 0.05, -0.04, 0.02, 0.02, -0.015, 0.3, 0.1, -0.05, 0.02])
    x *= 0.1
    step = mpc.solve(x, np.zeros((config.horizon + 1, 11)))
    # Error state in heading coordinates: position and velocity turned by Rz(psi).
    heading = rotation_inertial_from_body(x[6], x[7], 0.0)
    velocity = np.asarray(ca.DM(heading) @ x[3:6]).ravel()
    c, s = math.cos(x[8]), math.sin(x[8])
    position = np.array([c * x[0] + s * x[1], -s * x[0] + c * x[1], x[2]])
    # Rotor states: a 12-state measurement takes the previous command (none yet: hover).
    error = np.concatenate([position, velocity, x[6:12], np.zeros(4)])
    expected = -gain @ error
    # The rotor box is inactive (strictly inside), so the QP is unconstrained.
    assert np.all((step.inputs > mpc.qp.box[0] + 0.1) & (step.inputs < mpc.qp.box[1] - 0.1))
    a_c, a_s, low, high = hover.lag.voltage_rows()
    rotor = np.vstack([np.zeros(4), mpc.prediction(step)[:-1, 12:]])
    volts = a_c * step.inputs + a_s * rotor
    assert np.all((volts > low + 0.1) & (volts < high - 0.1))
    # OSQP at eps 1e-10 on a problem with inputs of order 0.1: 1e-7 covers its residuals.
    np.testing.assert_allclose(step.inputs[0], expected, rtol=0, atol=1e-7)
    assert step.failed is False


def test_terminal_weight_is_the_riccati_solution(crazyflie):
    mpc = LinearMpc(crazyflie)
    hover = mpc.hover
    q = scipy.linalg.block_diag(mpc.config.weights.state_matrix(), np.zeros((4, 4)))
    r = mpc.config.weights.input * np.eye(4)
    p = mpc.terminal
    residual = (
        hover.a.T @ p @ hover.a
        - p
        - hover.a.T
        @ p
        @ hover.b
        @ np.linalg.solve(r + hover.b.T @ p @ hover.b, hover.b.T @ p @ hover.a)
        + q
    )
    # DARE residual relative to |P| at rounding level of scipy's Schur solver.
    assert np.max(np.abs(residual)) < 1e-8 * np.max(np.abs(p))


def test_constraints_hold_in_closed_loop(crazyflie):
    """A 3 m step with tight tilt and speed limits: inputs inside the rotor box exactly,
    every plan within its soft limits up to its slack, the flight near the limits."""
    # No wall-time cap, so that the test does not depend on the machine's load.
    config = MpcConfig(
        max_tilt=math.radians(12),
        max_speed=1.0,
        max_vertical_speed=0.5,
        max_iter=40000,
    )
    mpc = LinearMpc(crazyflie, config=config)
    x0 = np.zeros(12)
    x0[2] = -1.0
    row = np.zeros(11)
    row[0:3] = (3.0, 0.0, -2.0)
    log = []
    states = fly_local(mpc, x0, 6.0, reference_row=row, log=log)
    omega = np.array([entry[1] for entry in log])
    assert np.all(omega <= crazyflie.omega_max * (1 + 1e-12))
    assert np.all(omega >= 0)
    a_c, a_s, v_low, v_high = mpc.hover.lag.voltage_rows()
    at_voltage_limit = False
    limits = config.soft_limits()
    solved = [step for _, _, step in log if step.status in ("solved", "solved inaccurate")]
    assert len(solved) == len(log)
    for step in solved:
        predicted = mpc.prediction(step) @ config.soft_matrix(mpc.n_states).T
        # The slack bounds each violation, up to the QP's primal residual (the solver
        # tolerance; the soft rows are relative to their limits); 1e-12 for rounding.
        margin = step.residual * limits + 1e-12
        assert np.all(np.abs(predicted) <= limits + step.slack + margin)
        assert np.all(step.slack >= 0)
        # The plan meets the rotor box to the same residual.
        margin = step.residual + 1e-12
        assert np.all(step.inputs >= mpc.qp.box[0] - margin)
        assert np.all(step.inputs <= mpc.qp.box[1] + margin)
        # And the speed loop's voltage rows (in volts: scaled by |a_c| ~ 20 V).
        rotor = np.vstack([step.x0[12:], mpc.prediction(step)[:-1, 12:]])
        volts = a_c * step.inputs + a_s * rotor
        assert np.all((volts >= v_low - 20 * margin) & (volts <= v_high + 20 * margin))
        at_voltage_limit |= bool(np.any(volts <= v_low + 1e-2) or np.any(volts >= v_high - 1e-2))
    # The voltage rows bind at some point (the step is aggressive).
    assert at_voltage_limit
    tilt = np.max(np.abs(states[:, 6:8]))
    # The plant is nonlinear and the limit soft: allow 2 degrees over the 12 degree limit.
    assert tilt < config.max_tilt + math.radians(2)
    assert np.max(np.abs(states[:, 3])) < 1.2 * config.max_speed
    assert mpc.statistics().failures == 0


def test_solver_failure_applies_shifted_plan(crazyflie):
    """One iteration can not solve the QP: the iterate is used and counted, never NaN."""
    mpc = LinearMpc(crazyflie, config=MpcConfig(max_iter=1))
    x = np.zeros(12)
    x[0] = 0.5
    step = mpc.solve(x, np.zeros((21, 11)))
    assert np.all(np.isfinite(step.omega))
    assert mpc.statistics().iteration_limited == 1
    # A genuine failure (NaN data) falls back to the shifted plan and is recorded.
    before = step.inputs.copy()
    bad = x.copy()
    bad[3] = np.nan
    step = mpc.solve(bad, np.zeros((21, 11)))
    assert step.failed and mpc.statistics().failures == 1
    np.testing.assert_array_equal(step.inputs[:-1], before[1:])


@pytest.mark.parametrize("case", ["wind", "mass"])
def test_offset_free(models, case):
    """Hummingbird (body and rotor drag) in 5 m/s wind, or 20 % heavier than its model:
    no steady-state position error while holding."""
    model = models("hummingbird")
    # Tight QP tolerance: at OSQP's default 1e-3 the inexact QP alone leaves ~0.5 mm (the
    # estimator is offset-free; the solver's answer is not exact).
    mpc = LinearMpc(model, config=MpcConfig(tolerance=1e-5))
    x0 = np.zeros(12)
    x0[2] = -2.0
    row = np.zeros(11)
    row[2] = -2.0
    wind = (4.0, 3.0, 0.0) if case == "wind" else (0.0, 0.0, 0.0)
    states = fly_local(mpc, x0, 8.0, reference_row=row, wind=wind,
                       mass_scale=1.2 if case == "mass" else 1.0)  # fmt: skip
    error = np.linalg.norm(states[-50:, 0:3] - row[0:3], axis=1)
    # The disturbance estimate converges with a 0.1 s time constant; after 7 s the
    # remaining error is far below 1 mm (without the estimate it is centimetres).
    assert np.max(error) < 1e-4
    assert np.linalg.norm(mpc.disturbance) > 0.1


def test_circle_tracking_crazyflie(crazyflie):
    """Radius 1 m, 0.2 Hz circle: position RMSE under 1 cm (issue 6 acceptance)."""
    reference = circle(1.0, 5.0, center=(0.0, 0.0, -1.0))
    mpc = LinearMpc(crazyflie, reference=reference, config=IDEAL)
    x0 = np.zeros(12)
    x0[0], x0[2] = 1.0, -1.0
    states = fly_local(mpc, x0, 10.0)
    time = np.arange(len(states)) / mpc.rate
    error = np.linalg.norm(states[:, 0:3] - reference.sample(time).position, axis=1)
    rmse = math.sqrt(np.mean(error**2))
    assert rmse < 0.01
    assert mpc.statistics().failures == 0


def test_yaw_is_handled_in_any_heading(crazyflie):
    """A hold at yaw 170 deg from yaw -170 deg turns 20 deg (through +-180), not 340."""
    mpc = LinearMpc(crazyflie, config=IDEAL)
    x0 = np.zeros(12)
    x0[8] = math.radians(-170)
    row = np.zeros(11)
    row[9] = math.radians(170)
    states = fly_local(mpc, x0, 3.0, reference_row=row)
    yaw = np.unwrap(states[:, 8])
    assert np.min(yaw) > math.radians(-195)
    error = math.remainder(states[-1, 8] - row[9], 2 * math.pi)
    assert abs(error) < 1e-3
    assert np.max(np.abs(states[-1, 0:3])) < 1e-3


def test_config_rejects_bad_values():
    with pytest.raises(ValueError, match="horizon"):
        MpcConfig(horizon=0)
    with pytest.raises(ValueError, match="max_tilt"):
        MpcConfig(max_tilt=2.0)


def test_circle_through_fly(crazyflie):
    """The same circle through rotoropt.fly (motor dynamics and speed loop in the plant):
    RMSE under 1 cm, and fly stores the MPC's statistics."""
    reference = circle(1.0, 5.0, center=(0.0, 0.0, -1.0))
    result = rotoropt.fly(crazyflie, reference, controller=LinearMpc(crazyflie), duration=8.0)
    assert result.metrics().rmse < 0.01
    assert result.controller_info["failures"] == 0
    assert result.controller_info["steps"] == 400


@pytest.mark.parametrize("controller", ["lmpc", "nmpc"])
def test_cli_fly_controller(controller, capsys):
    """`rotoropt fly crazyflie --controller lmpc|nmpc --json`: the circle within 1 cm."""
    from rotoropt.cli import main

    args = ["fly", "crazyflie", "--trajectory", "circle", "--radius", "1", "--period", "5"]
    status = main([*args, "--duration", "4", "--controller", controller, "--json"])
    assert status == 0
    metrics = json.loads(capsys.readouterr().out)
    assert metrics["rmse"] < 0.01


def _step_flight(model, controller, duration):
    """The comparison study's 2 m step north through fly, motor dynamics on (the MPC's
    command goes through the speed loop); returns the FlightResult."""
    reference = rotoropt.references.step((2.0, 0.0, -1.0), start=(0.0, 0.0, -1.0))
    return rotoropt.fly(model, reference, controller=controller, duration=duration)


# Max tilt over the 35 deg soft limit allowed in closed loop: the plan keeps the tilt
# within its slack (< 0.5 deg with the default weights); the plant is nonlinear and its
# rotors follow the speed loop, not the lag model, which adds up to about 1 deg.
TILT_TOLERANCE = math.radians(1.5)


@pytest.mark.parametrize("name", ["crazyflie", "hummingbird"])
def test_step_with_motor_dynamics(models, name):
    """2 m step with motor dynamics (Crazyflie: 72 ms motors): no divergence, settled,
    within the tilt soft limit. Without the lag model it diverged at t = 0.13 s."""
    model = models(name)
    # No wall-time cap, so that the test does not depend on the machine's load.
    mpc = LinearMpc(model, config=MpcConfig())
    result = _step_flight(model, mpc, 3.0)
    assert result.metrics().settling_time < 2.0
    assert np.max(np.abs(result.state[:, 6:8])) < mpc.config.max_tilt + TILT_TOLERANCE
    assert result.position_error[-1] < 0.01
    assert result.controller_info["failures"] == 0
