"""Tuning: NLP core on an analytic problem, infeasibility handling, objective gradient."""

import casadi as ca
import numpy as np
import pytest

from rotoropt.model._model import Model
from rotoropt.pid._gains import default_gains, gain_layout
from rotoropt.tuning._nlp import minimise
from rotoropt.tuning._objective import Scenario, build_objective
from rotoropt.tuning._tune import decision_groups
from rotoropt.vehicle._file import load_vehicle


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
    assert solution.converged and solution.status == "Solve_Succeeded"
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
    assert not solution.converged and solution.status == "Maximum_Iterations_Exceeded"
    assert "without converging" in solution.message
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


@pytest.fixture(scope="module")
def small_problem():
    """Hummingbird, two 0.3 s scenarios on the SX virtual machine (no compiler needed)."""
    from rotoropt.tuning._tune import tuning_problem

    model = Model(load_vehicle("hummingbird"))
    gains = default_gains(model, dt=2e-3)
    scenarios = (Scenario("step north", target=(1.0, 0.0, 0.0)), Scenario("yaw", yaw=0.5))
    problem = tuning_problem(
        model, gains, scenarios=scenarios, duration=0.3, ms_points=40, compiled=False
    )
    return model, gains, scenarios, problem


def test_simulation_function_gradient_matches_symbolic_route(small_problem):
    """The cached numeric Callback (what ipopt calls) against the symbolic unrolled loop."""
    model, gains, scenarios, problem = small_problem
    built = build_objective(model, gains, scenarios=scenarios, duration=0.3)
    # Away from the defaults (log-gains 0, D terms 0): every gain matters.
    theta = problem.theta_of(gains) + 0.1
    g = ca.MX.sym("g", gains.vector().size)
    t = built.terms(g)
    total = t[0] + sum(w * t[k + 1] for k, w in enumerate(problem.weights))
    symbolic = ca.Function("f", [g], [total, ca.gradient(total, g)])
    value, gradient = (np.asarray(v).ravel() for v in symbolic(problem.gains(theta)))
    j, _, _ = problem.simulation.values(theta)
    d_cost = problem.simulation.derivatives(theta)
    # Same expressions evaluated through two Function graphs: equal to rounding. The
    # log-gains' chain rule by hand: dg/dtheta_j = mapping[:, j] exp(theta_j).
    assert j == pytest.approx(value[0], rel=1e-10)
    chain = np.where(problem.log, np.exp(theta), 1.0)
    np.testing.assert_allclose(d_cost, (gradient @ problem.mapping) * chain, rtol=1e-8, atol=1e-12)
    # ipopt's view: the Jacobian of the Callback through CasADi's AD machinery.
    x = ca.MX.sym("x", theta.size)
    jac = ca.Function("cost_jacobian", [x], [ca.jacobian(problem.cost(x), x)])
    np.testing.assert_allclose(np.asarray(jac(theta)).ravel(), d_cost, rtol=1e-12)


def test_cost_request_runs_no_reverse_sweep_and_equals_the_gradient_runs_cost(small_problem):
    """ipopt's cost request simulates forward only (the reverse sweep is several forward
    simulations' work and most line-search trials are rejected); the forward cost is the
    gradient run's bit for bit, so ipopt's path does not depend on which ran first."""
    from rotoropt.tuning._function import SimulationFunction

    _, _, _, problem = small_problem
    fresh = SimulationFunction(
        problem.simulation.objective,
        problem.base,
        problem.mapping,
        problem.options.term_weights,
        problem.log,
    )
    theta = np.clip(0.05 + problem.lower * 0, problem.lower, problem.upper)
    x = ca.MX.sym("x", theta.size)
    cost = float(ca.Function("cost", [x], [fresh(x)])(theta))
    assert (fresh.simulations, fresh.gradients) == (1, 0)
    fresh.derivatives(theta)
    assert fresh.gradients == 1
    j, _, _ = problem.simulation.objective.gradient(
        problem.simulation.gains(theta), problem.options.term_weights
    )[:3]
    assert cost == j


def test_derivative_free_baseline_keeps_best_feasible(small_problem):
    from rotoropt.tuning._baseline import tune_derivative_free

    _, gains, _, problem = small_problem
    result = tune_derivative_free(problem, gains, method="nelder-mead", max_evaluations=12)
    assert result.evaluations == 12
    assert result.cost <= result.initial_cost
    theta = problem.theta_of(result.gains)
    j = problem.simulation.values(theta)[0]
    assert j == pytest.approx(result.cost, rel=1e-9)
    # The defaults meet Ms <= 1.7 here, so a feasible point was seen and the best kept.
    assert result.feasible
    assert np.all(np.asarray(problem.constraint_ms(theta)).ravel() <= problem.upper_g + 1e-9)
    de = tune_derivative_free(problem, gains, method="differential-evolution", max_evaluations=20)
    assert de.evaluations <= 20 and de.cost <= de.initial_cost


def test_robust_and_multi_start_on_a_small_case():
    from rotoropt import tune_pid
    from rotoropt.tuning._objective import dispersions

    model = Model(load_vehicle("hummingbird"))
    plants = dispersions(model)
    layout = model.parameters
    # Nominal, mass and inertia x1.2 and x0.8, kT x0.9 (the dispersions).
    mass = plants[layout.index("mass")] / layout.values[layout.index("mass")]
    assert mass == pytest.approx([1.0, 1.2, 0.8, 1.0])
    scenarios = (Scenario("step up", target=(0.0, 0.0, -1.0)),)
    common = dict(scenarios=scenarios, duration=0.3, max_iter=3, compiled=False, ms_points=40)
    robust = tune_pid(model, robust=True, **common)
    nominal = tune_pid("hummingbird", **common)  # a preset name is resolved like fly's
    # Four plants flown: the robust cost at the defaults differs from the nominal one.
    assert robust.initial_cost != pytest.approx(nominal.initial_cost, rel=1e-6)
    assert robust.feasible and robust.cost <= robust.initial_cost
    # Three iterations cannot converge; the result says so rather than passing the best
    # iterate off as a solution.
    assert not nominal.converged and nominal.status == "Maximum_Iterations_Exceeded"
    assert nominal.to_dict()["converged"] is False and nominal.to_dict()["iterations"] == 3
    multi = tune_pid(model, multi_start=2, seed=1, **common)
    assert {h.start for h in multi.history} == {0, 1}
    assert multi.cost <= nominal.cost + 1e-12  # the first start is the single-start run


def test_ms_bound_is_on_the_channels_at_the_plant_input(small_problem):
    """``ms_max`` bounds the loop-at-a-time sensitivities at the plant input (issue 13), the
    numbers the result reports: the constraint's peak per channel equals ``input_margins``'
    Ms. The 40-point constraint grid misses the dense grid's peak by at most a few percent
    and never overshoots it (a sampled maximum)."""
    from rotoropt.pid._margins_input import input_margins

    model, gains, scenarios, problem = small_problem
    theta = problem.theta_of(gains) + 0.1
    rows = np.asarray(problem.constraint_ms(theta)).ravel().reshape(4, -1)
    assert all(label.startswith("|S_in| ") for label in problem.labels)
    margins, _ = input_margins(problem.channels, problem.system, problem.gains(theta))
    dense = np.array([m.ms for m in margins.values()])
    assert np.all(rows.max(axis=1) <= dense * (1 + 1e-9))
    np.testing.assert_allclose(rows.max(axis=1), dense, rtol=0.05)


def test_solution_stays_within_the_stated_bounds():
    """ipopt relaxes bounds by 1e-8: ``(t + 1)^2`` on ``[0, 5]`` came back as t = -1e-8, and a
    gain of -4e-10 made ``PidGains`` refuse the tuned vector after a long run. The returned
    point is clipped to the bounds (the optimum here is the bound itself)."""
    t = ca.MX.sym("t")
    solution = minimise(ca.Function("J", [t], [(t + 1) ** 2]), [0.5], [0.0], [5.0])
    assert solution.converged and solution.x[0] == 0.0


def test_halves_in_a_child_process_equal_the_in_process_sum(small_problem):
    """The flights split in two halves, the second flown in a forked process: the numbers are
    those of the same two Functions evaluated in the parent (bit for bit), and those of the
    single mapped Function over all flights to rounding (the sums are taken in another
    order)."""
    import multiprocessing
    import os
    import threading

    from rotoropt.tuning._halves import Halves

    model, gains, scenarios, problem = small_problem
    objective = problem.simulation.objective
    g = problem.gains(problem.theta_of(gains) + 0.1)
    weights = np.asarray(problem.options.term_weights, float)
    # The child runs where fork exists, there are two cores (Linux CI: both) and no other
    # Python thread runs (an earlier test's Dask cluster may have left one).
    can_fork = (
        "fork" in multiprocessing.get_all_start_methods()
        and (os.cpu_count() or 1) >= 2
        and threading.active_count() == 1
    )
    forked = objective.gradient(g, weights)
    assert objective.halves.forked is can_fork
    serial = Halves(objective.halves._parts, fork=False)
    outs = serial("gradient", g, weights)
    assert not serial.forked and len(outs) == 2
    np.testing.assert_array_equal(forked[2], outs[0][0].ravel() + outs[1][0].ravel())
    np.testing.assert_array_equal(forked[3], outs[0][2].ravel() + outs[1][2].ravel())
    full = objective.cost_gradient(g, weights, *objective.data)
    assert forked[0] == pytest.approx(float(full[0]), rel=1e-12)
    assert forked[1] == pytest.approx(float(full[1]), rel=1e-12)
    np.testing.assert_allclose(forked[3], np.asarray(full[3]).ravel(), rtol=1e-10, atol=1e-14)
    objective.close()
    assert not objective.halves.forked
    assert objective.evaluate(g, weights)[0] == pytest.approx(forked[0], rel=1e-15)
    objective.close()


def test_halves_never_fork_a_process_that_runs_other_threads(small_problem):
    """A fork copies only the calling thread, so a lock another thread holds (a Dask
    worker's, a GUI's) would stay locked in the child: with a second Python thread alive
    both halves run in the parent, with the numbers of the serial halves bit for bit."""
    import threading

    from rotoropt.tuning._halves import Halves

    model, gains, scenarios, problem = small_problem
    objective = problem.simulation.objective
    g = problem.gains(problem.theta_of(gains) + 0.1)
    weights = np.asarray(problem.options.term_weights, float)
    halves = Halves(objective.halves._parts, fork=True)
    release = threading.Event()
    other = threading.Thread(target=release.wait, daemon=True)
    other.start()
    try:
        outs = halves("gradient", g, weights)
    finally:
        release.set()
        other.join()
    assert not halves.forked
    serial = Halves(objective.halves._parts, fork=False)("gradient", g, weights)
    for got, want in zip(outs, serial, strict=True):
        for a, b in zip(got, want, strict=True):
            np.testing.assert_array_equal(a, b)


def test_ms_constraint_equals_numpys_complex_inverse(small_problem):
    """The Ms constraint (the embedded 8 x 8 real inverse, mapped over the frequency grid)
    against numpy's complex inverse of ``I + L(j w)`` from the same loop on numbers: equal
    to rounding (1e-12 relative: an 8 x 8 solve against a 4 x 4 complex one, |S| ~ 1),
    channel-major as the labels say, at three points of the decision space."""
    from rotoropt.pid._margins_input import _loop_pairs
    from rotoropt.pid._margins_loops import frequency_grid

    _, gains, _, problem = small_problem
    channels = problem.channels
    omega = frequency_grid(
        min(c.loops[0].sample_time for c in channels), points=problem.options.ms_points
    )
    assert len(problem.labels) == 4 * omega.size
    assert problem.labels[0].startswith("|S_in| collective @")
    assert problem.labels[-1].startswith("|S_in| yaw @")
    for shift in (0.0, 0.3, -0.4):
        theta = problem.theta_of(gains) + shift
        g = ca.DM(problem.gains(theta))
        rows_re, rows_im = _loop_pairs(channels, problem.system, g, omega)
        re = np.stack([np.asarray(r, float) for r in rows_re], axis=1)
        im = np.stack([np.asarray(r, float) for r in rows_im], axis=1)
        s_ii = np.abs(np.diagonal(np.linalg.inv(np.eye(4) + re + 1j * im), axis1=1, axis2=2))
        np.testing.assert_allclose(
            np.asarray(problem.constraint_ms(theta)).ravel(), s_ii.T.ravel(), rtol=1e-12
        )
