"""Tuning: NLP core on an analytic problem, infeasibility handling, objective gradient."""

import casadi as ca
import numpy as np
import pytest

from rotoropt._gains import default_gains, gain_layout
from rotoropt._model import Model
from rotoropt._tuning import decision_groups
from rotoropt._tuning_nlp import minimise
from rotoropt._tuning_objective import Scenario, build_objective
from rotoropt._vehicle_file import load_vehicle


def _integrator_cost(rho: float, dt: float, duration: float) -> ca.Function:
    """ISE + rho * effort of a unit step on 1/s with P control, forward Euler, mapaccum."""
    x, k, c = ca.SX.sym("x"), ca.SX.sym("k"), ca.SX.sym("c")
    e = 1 - x
    u = k * e
    step = ca.Function(
        "s", [ca.vertcat(x, c), k], [ca.vertcat(x + dt * u, c + dt * (e**2 + rho * u**2))]
    )
    theta = ca.MX.sym("theta")
    final = step.mapaccum(int(round(duration / dt)))(ca.DM([0, 0]), theta)
    return ca.Function("J", [theta], [final[1, -1]])


def test_integrator_plant_optimum_is_found():
    """J(k) = 1/(2k) + rho k/2 on 1/s, so k* = 1/sqrt(rho)."""
    rho, dt = 0.25, 1e-3
    progress = []
    solution = minimise(
        _integrator_cost(rho, dt, 8.0), [0.5], [0.01], [50.0], progress=progress.append
    )
    assert solution.success, solution.message
    # Forward Euler gives J_d(k) = (1 + rho k^2) / (k (2 - k dt)): its optimum differs from
    # the continuous one by O(k dt) = 2e-3 relative; e^{-k T} = e^{-16} truncation is nil.
    assert solution.x[0] == pytest.approx(1 / np.sqrt(rho), rel=3e-3)
    k = np.linspace(1.9, 2.1, 200001)
    discrete = k[np.argmin((1 + rho * k**2) / (k * (2 - k * dt)))]
    assert solution.x[0] == pytest.approx(discrete, rel=1e-5)  # ipopt tol 1e-6 on J
    assert progress and progress[0].iteration == 0 and progress[-1].cost <= progress[0].cost


def test_infeasible_constraint_returns_initial_and_names_it():
    cost = _integrator_cost(0.25, 1e-2, 5.0)
    theta = ca.MX.sym("theta")
    impossible = ca.Function("g", [theta], [theta])
    solution = minimise(
        cost, [1.0], [0.5], [5.0], constraint=impossible, constraint_upper=0.2, labels=("gain k",)
    )
    assert not solution.success and not solution.feasible
    assert solution.x[0] == 1.0
    assert "gain k" in solution.message and "by 0.8" in solution.message


def test_best_feasible_is_kept_when_ipopt_stops_early():
    cost = _integrator_cost(0.25, 1e-3, 8.0)
    solution = minimise(cost, [0.1], [0.01], [50.0], max_iter=2)
    assert not solution.success and solution.feasible
    assert solution.cost <= solution.initial_cost
    assert solution.cost == pytest.approx(min(h.cost for h in solution.history))


def test_symmetric_groups_have_at_least_twelve_gains():
    groups = decision_groups(symmetric=True)
    assert len(groups) == 16 and ("rate_p_roll", "rate_p_pitch") in groups
    assert len(decision_groups(symmetric=False, filters=True)) == 26


def test_objective_gradient_matches_central_differences():
    model = Model(load_vehicle("hummingbird"))
    gains = default_gains(model)
    scenarios = (Scenario("step north", target=(1.0, 0.0, 0.0)), Scenario("yaw", yaw=0.5))
    built = build_objective(model, gains, scenarios=scenarios, duration=0.4, objective="itae")
    g = ca.MX.sym("g", gains.vector().size)
    total = ca.sum1(built.terms(g))
    f = ca.Function("f", [g], [total, ca.gradient(total, g)])
    x = gains.vector()
    _, analytic = (np.asarray(v).ravel() for v in f(x))
    for name in ("pos_p_x", "vel_p_x", "att_p_yaw", "rate_p_pitch", "rate_i_yaw"):
        i = gain_layout().index(name)
        h = 1e-5 * x[i]
        up, down = x.copy(), x.copy()
        up[i] += h
        down[i] -= h
        numeric = (float(f(up)[0]) - float(f(down)[0])) / (2 * h)
        # The closed loop's clamps and limits are inactive at these small steps, so the cost
        # is smooth; central differences are then good to ~1e-6 relative.
        assert analytic[i] == pytest.approx(numeric, rel=1e-4, abs=1e-10)
