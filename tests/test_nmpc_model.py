"""The NMPC's prediction model: the plant's model with the closed-form inflow start.

The controller predicts with :func:`rotoropt.mpc._nmpc_model.prediction_model` (no Newton steps
on Glauert's equation) while the plant keeps the converged inflow: these tests bound that
simplification where the module notes say it holds, and show where it stops holding.
"""

import math

import casadi as ca
import numpy as np
import pytest

import rotoropt
from rotoropt.analysis._trim import trim
from rotoropt.model._integrators import RK4
from rotoropt.mpc._config import HoverModel, MpcConfig
from rotoropt.mpc._nmpc_model import (
    PREDICTION_INFLOW_STEPS,
    PREDICTION_LAG_SUBSTEPS,
    PREDICTION_TABLEAU,
    lag_step,
    prediction_model,
)
from rotoropt.physics._rigid_body import ATTITUDE, POSITION, RATES, VELOCITY

# Body velocities (m/s): climb (-z), descents to the MPC's 3 m/s soft limit, forward flight.
_FLIGHT = [(0, 0, -2), (0, 0, 1), (0, 0, 3), (1.3, 0, 0), (3, 0, 0), (6, 0, 0), (10, 0, 0)]


def _torques(model, velocity, omega):
    x = np.zeros(12)
    x[3:6] = velocity
    return np.asarray(model.wrench(x, omega, np.zeros(3))[3], dtype=float).ravel()


@pytest.mark.parametrize(("name", "bound"), [("crazyflie", 0.005), ("hummingbird", 0.025)])
def test_torque_within_the_stated_bound(models, name, bound):
    """Rotor torque of the prediction model against the plant's, in units of the hover
    torque: within the bound the module notes state (0.5 %, 2.5 %), while the quadratic
    torque (the vehicle without diameters) is off by more than 4 % somewhere: the bound
    is not loose enough to hold for any model."""
    plant = models(name)
    predictor = prediction_model(plant)
    quadratic = models(f"{name}:no-diameter")
    omega = trim(plant).rotor_speed
    hover = _torques(plant, (0, 0, 0), omega)
    worst, worst_quadratic = 0.0, 0.0
    for velocity in _FLIGHT:
        reference = _torques(plant, velocity, omega)
        worst = max(worst, np.max(np.abs(_torques(predictor, velocity, omega) - reference) / hover))
        error = np.abs(_torques(quadratic, velocity, omega) - reference) / hover
        worst_quadratic = max(worst_quadratic, np.max(error))
    assert worst < bound
    assert worst_quadratic > 0.04


def test_exact_in_hover_and_climb(models):
    """The closed-form start is Glauert's exact root in hover and axial climb (to
    rounding: the Newton steps then change nothing), and the thrust never depends on it."""
    plant = models("hummingbird")
    predictor = prediction_model(plant)
    omega = trim(plant).rotor_speed
    for velocity in [(0, 0, 0), (0, 0, -1), (0, 0, -5)]:
        x = np.zeros(12)
        x[3:6] = velocity
        for k in range(4):  # force, moment, thrust, torque
            np.testing.assert_allclose(
                np.asarray(predictor.wrench(x, omega, np.zeros(3))[k], dtype=float),
                np.asarray(plant.wrench(x, omega, np.zeros(3))[k], dtype=float),
                rtol=1e-12,
                atol=1e-15,
            )


def test_stops_holding_in_the_vortex_ring(models):
    """In a fast descent (2.2 v_h, past the vortex-ring state) the start stays on the climb
    branch: the induced velocity is off by more than v_h, where the plant's closure has
    it below v_h (the module notes say where the simplification stops holding)."""
    plant = models("crazyflie")
    predictor = prediction_model(plant)
    omega = trim(plant).rotor_speed
    x = np.zeros(12)
    v_h = float(np.asarray(plant.inflow(x, omega, np.zeros(3))[1]).ravel()[0])
    x[5] = 2.2 * v_h  # descending (body z down)
    induced = [np.asarray(m.inflow(x, omega, np.zeros(3))[0]).ravel() for m in (plant, predictor)]
    assert np.all(induced[0] < v_h)
    assert np.min(induced[1] - induced[0]) > v_h


def test_prediction_model_is_built_once_and_only_when_needed(models):
    """One prediction model per plant model; a vehicle without momentum-theory rotors is
    predicted with its own model."""
    plant = models("crazyflie")
    assert prediction_model(plant) is prediction_model(plant)
    assert prediction_model(plant).inflow_steps == PREDICTION_INFLOW_STEPS
    quadratic = models("crazyflie:no-diameter")
    assert prediction_model(quadratic) is quadratic


@pytest.mark.parametrize("steps", [-1, 1.5, True])
def test_model_refuses_bad_inflow_steps(steps):
    with pytest.raises(ValueError, match="inflow_steps"):
        rotoropt.Model(rotoropt.load_vehicle("crazyflie"), inflow_steps=steps)


# Command changes (relative thrust per rotor) and the allowed one-step errors per block
# (position, velocity, attitude, rates), as fractions of the block's move.
_SMALL_CHANGE = ((-0.03, 0.04, 0.03, -0.03), (5e-3, 0.1, 0.1, 0.03))
_LARGE_CHANGE = ((-0.45, 0.45, 0.4, -0.4), (5e-3, 0.15, 0.1, 0.03))


@pytest.mark.parametrize("command, bounds", [_SMALL_CHANGE, _LARGE_CHANGE], ids=["small", "large"])
def test_prediction_step_against_a_fine_integration(models, command, bounds):
    """The NMPC's one-step prediction (one RK4 step with the exact lag) against 64 RK4
    substeps of the same dynamics, from a tilted, turning state. Simpson's rule integrates
    the lag transient exp(-t / tau_cl) over a step of dt / tau_cl = 3 to 2.2 %.
    Small change (3-4 % of hover thrust per rotor), measured: position 0.02 %, velocity
    7.0 %, attitude 5.7 %, rates 2.3 % of their moves (their moves are small here). Large
    change (40-45 %, a saturated figure-eight's): position 0.05 %, velocity 12.8 %,
    attitude 5.5 %, rates 2.0 %; Kutta's third-order method, with the same nodes in time,
    gives 22 % and 4.2 % there (and doubled the NMPC's figure-eight RMSE), so the bounds
    of 15 % and 3 % tell the two apart. The rotor states are the exact lag in both
    (1e-12)."""
    plant = models("crazyflie")
    config = MpcConfig()
    hover = HoverModel(plant, config.dt, lag=True, speed_loop_gain=config.speed_loop_gain)
    assert math.isclose(config.dt / np.max(hover.lag.time_constant), 3.0, rel_tol=0.1)
    model = prediction_model(plant)
    fine = lag_step(model, hover, config.dt, ca.SX, 64, RK4)
    step = lag_step(model, hover, config.dt, ca.SX, PREDICTION_LAG_SUBSTEPS, PREDICTION_TABLEAU)
    x = np.zeros(16)
    x[3:12] = (1.0, -0.5, 0.2, 0.2, -0.1, 0.5, 0.3, -0.2, 0.1)
    x[12:] = (0.02, -0.01, 0.01, -0.02)
    command = np.array(command)
    exact = np.asarray(fine(x, command, np.zeros(6))).ravel()
    predicted = np.asarray(step(x, command, np.zeros(6))).ravel()
    error, move = np.abs(predicted - exact), np.abs(exact - x)
    for rows, bound in zip((POSITION, VELOCITY, ATTITUDE, RATES), bounds, strict=True):
        assert np.max(error[rows]) <= bound * np.max(move[rows]), rows
    np.testing.assert_allclose(predicted[12:], exact[12:], rtol=0, atol=1e-12)
