"""Integrators: Runge-Kutta order against cvodes, analytic free fall and climb, tableau checks."""

import math

import casadi as ca
import numpy as np
import pytest

import rotoropt
from rotoropt.model import EULER, HEUN, RK3, RK4, ButcherTableau, cvodes_step, explicit_rk_step

HORIZON = 0.5  # s
SUBSTEPS = (8, 16, 32, 64)


@pytest.fixture(scope="module")
def tumbling(models):
    """The Hummingbird tumbling and accelerating: a nonlinear, non-polynomial test problem."""
    model = models("hummingbird")
    omega = rotoropt.analysis.hover_rotor_speeds(model) * np.array([1.1, 0.95, 1.05, 0.9])
    x0 = np.zeros(12)
    x0[3:6] = [2.0, -1.0, 0.5]
    x0[6:9] = [0.2, -0.1, 0.3]
    x0[9:12] = [1.5, -2.0, 1.0]
    reference = np.asarray(cvodes_step(model.dynamics, HORIZON)(x0, omega)).ravel()
    return model, x0, omega, reference


@pytest.mark.parametrize("tableau", [EULER, HEUN, RK3, RK4], ids=lambda t: t.name)
def test_convergence_order_against_cvodes(tumbling, tableau):
    model, x0, omega, reference = tumbling
    errors = []
    for n in SUBSTEPS:
        step = explicit_rk_step(model.dynamics, HORIZON, tableau, substeps=n)
        errors.append(np.linalg.norm(np.asarray(step(x0, omega)).ravel() - reference))
    # The smallest RK4 error (~1e-8) stays far above cvodes' 1e-12 tolerances.
    assert min(errors) > 1e3 * 1e-12
    slope = -np.polyfit(np.log(HORIZON / np.array(SUBSTEPS)), np.log(errors), 1)[0]
    # Order from a log-log fit over a factor 8 in dt: within +-0.5 of the nominal order.
    assert abs(-slope - tableau.order) < 0.5, f"{tableau.name}: fitted order {-slope:.3f}"


@pytest.mark.parametrize("name", ["crazyflie", "racer-5in"])
def test_free_fall_at_any_attitude(models, name):
    # Rotors stopped, no rates: the attitude stays, the body falls with g along +z (NED),
    # keeping its initial horizontal velocity. Both vehicles have no drag at zero rotor speed.
    model = models(name)
    g = model.vehicle.gravity
    x0 = np.zeros(12)
    x0[6:9] = [0.3, -0.2, 1.0]
    r_nb = np.asarray(rotoropt.physics.rotation_body_from_inertial(*x0[6:9]))
    velocity_n = np.array([1.0, -2.0, -3.0])  # m/s, NED: moving up at first
    x0[3:6] = r_nb @ velocity_n
    t = 1.5
    result = rotoropt.simulate(model, x0, np.zeros(model.n_rotors), duration=t, dt=0.01)
    expected = velocity_n * t + np.array([0, 0, 0.5 * g * t**2])
    # RK4 is exact for this quadratic motion: rounding over 150 steps only.
    np.testing.assert_allclose(result.final_state[0:3], expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(result.final_state[6:12], x0[6:12], rtol=0, atol=1e-14)


def test_constant_thrust_climb(models):
    model = models("hexacopter")
    vehicle = model.vehicle
    omega = rotoropt.analysis.hover_rotor_speeds(model) * math.sqrt(1.2)  # 1.2 x the weight
    thrust = sum(r.propeller.k_thrust * w**2 for r, w in zip(vehicle.rotors, omega, strict=True))
    acceleration = vehicle.gravity - thrust / vehicle.mass  # along +z (down): negative
    t = 2.0
    result = rotoropt.simulate(model, np.zeros(12), omega, duration=t, dt=0.01)
    np.testing.assert_allclose(result["z"][-1], 0.5 * acceleration * t**2, rtol=1e-12)
    np.testing.assert_allclose(result["w"][-1], acceleration * t, rtol=1e-12)
    assert acceleration == pytest.approx(-0.2 * vehicle.gravity, rel=1e-12)
    # No rotation, no horizontal motion (rounding only).
    assert np.max(np.abs(result.state[:, [0, 1, 3, 4, 6, 7, 8, 9, 10, 11]])) < 1e-12


def test_cvodes_matches_an_exponential():
    x = ca.SX.sym("x", 2)
    rate = ca.SX.sym("k")
    f = ca.Function("decay", [x, rate], [-rate * x])
    step = cvodes_step(f, 2.0)
    result = np.asarray(step([1.0, -3.0], 0.7)).ravel()
    # cvodes at rtol = atol = 1e-12.
    np.testing.assert_allclose(result, np.array([1.0, -3.0]) * math.exp(-1.4), rtol=1e-9)


def test_rk_step_is_differentiable(models):
    # The step is a CasADi Function: its Jacobian is exact and usable in optimisation.
    model = models("racer-5in")  # no drag: at hover nothing else depends on u
    step = explicit_rk_step(model.dynamics, 0.01)
    x, u = ca.SX.sym("x", 12), ca.SX.sym("u", 4)
    jac = ca.Function("step_jacobian", [x, u], [ca.jacobian(step(x, u), x)])
    a = np.asarray(jac(np.zeros(12), rotoropt.analysis.hover_rotor_speeds(model)))
    # Position integrates velocity: d x_next / d u = dt exactly (no other path at hover).
    assert a[0, 3] == pytest.approx(0.01, rel=1e-12)
    assert np.all(np.isfinite(a))


def test_bad_tableaus_and_steps():
    with pytest.raises(ValueError, match="sum to"):
        ButcherTableau("bad", ((0.0,),), (0.9,), (0.0,), 1)
    with pytest.raises(ValueError, match="strictly lower triangular"):
        ButcherTableau("implicit", ((0.5,),), (1.0,), (0.5,), 1)
    with pytest.raises(ValueError, match="row sums"):
        ButcherTableau("c", ((0.0, 0.0), (1.0, 0.0)), (0.5, 0.5), (0.0, 0.5), 2)
    f = ca.Function("f", [ca.SX.sym("x")], [ca.SX.sym("x") * 0])
    with pytest.raises(ValueError, match="dt = 0"):
        explicit_rk_step(f, 0)
    with pytest.raises(ValueError, match="dt = -1"):
        cvodes_step(f, -1.0)
    with pytest.raises(ValueError, match="substeps = 0"):
        explicit_rk_step(f, 0.1, substeps=0)


def test_integrator_is_one_name_everywhere(models):
    """``integrator=`` takes a name or a tableau in simulate, ClosedLoop and fly alike;
    ``tableau=`` is the deprecated former name and gives the same run."""
    import warnings

    from rotoropt.model import INTEGRATORS, simulate
    from rotoropt.sim import ClosedLoop

    model = models("crazyflie")
    hover = rotoropt.analysis.hover_rotor_speeds(model)
    runs = {}
    for key, kwargs in {"name": {"integrator": "rk3"}, "tableau": {"integrator": RK3}}.items():
        runs[key] = simulate(model, np.zeros(12), hover * 1.01, duration=0.05, **kwargs).state
    with pytest.warns(DeprecationWarning, match="integrator="):
        runs["old"] = simulate(model, np.zeros(12), hover * 1.01, duration=0.05, tableau=RK3).state
    np.testing.assert_array_equal(runs["name"], runs["tableau"])
    np.testing.assert_array_equal(runs["name"], runs["old"])
    assert set(INTEGRATORS) == {"euler", "heun", "rk3", "rk4"}
    assert ClosedLoop(model, integrator="rk4").tableau is RK4
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert ClosedLoop(model, integrator=HEUN).tableau is HEUN
    with pytest.raises(ValueError, match="integrator = 'rk5': choose one of"):
        simulate(model, np.zeros(12), hover, duration=0.05, integrator="rk5")
