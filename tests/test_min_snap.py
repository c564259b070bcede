"""Minimum-snap trajectories: constraints, optimality and the closed-form rest-to-rest case."""

import numpy as np
import pytest
import scipy.linalg

from rotoropt.errors import TrajectoryError
from rotoropt.references import min_snap
from rotoropt.references._min_snap import _qp_matrices, snap_cost

POINTS = np.array([(0, 0, -1), (2, 1, -2), (3, -1, -2.5), (1, -2, -1), (0, 0, -1.5)], float)
TIMES = np.array([0.0, 1.5, 2.5, 4.5, 6.0])
# OSQP polishes the (all active) equalities with a KKT solve: constraint and optimality
# residuals end at rounding level times the conditioning of the 7th-order basis; 1e-7 m
# (and the same, relative, on higher derivatives) leaves a wide margin.
TOL = 1e-7


@pytest.fixture(scope="module")
def trajectory():
    return min_snap(POINTS, TIMES, yaw=0.3)


def test_passes_through_waypoints_at_rest_ends(trajectory):
    np.testing.assert_allclose(trajectory.derivative(TIMES, 0), POINTS, atol=TOL)
    for order in (1, 2, 3):
        ends = trajectory.derivative(TIMES[[0, -1]], order)
        np.testing.assert_allclose(ends, 0.0, atol=TOL)
    samples = trajectory.sample(np.array([-1.0, 7.0]))
    np.testing.assert_allclose(samples.position, POINTS[[0, -1]], atol=TOL)
    np.testing.assert_array_equal(samples.velocity, 0.0)
    np.testing.assert_array_equal(samples.yaw, 0.3)


@pytest.mark.parametrize("order", range(7))
def test_derivatives_continuous_at_joins(trajectory, order):
    # 1..4 are constraints; 5 and 6 come out continuous only at the optimum (natural
    # conditions), so they test that OSQP minimised the cost. The 7th derivative jumps.
    for knot in TIMES[1:-1]:
        left = trajectory.derivative(np.array([knot - 1e-13]), order)
        right = trajectory.derivative(np.array([knot]), order)
        scale = 1.0 + np.max(np.abs(right))
        np.testing.assert_allclose(left, right, atol=TOL * scale)


def test_seventh_derivative_jumps(trajectory):
    knot = TIMES[1]
    jump = trajectory.derivative([knot - 1e-13], 7) - trajectory.derivative([knot], 7)
    assert np.max(np.abs(jump)) > 1.0


def test_feed_forward_is_the_derivative(trajectory):
    h = 1e-5  # central differences: h^2 |p'''| / 6 < 1e-8 for this trajectory
    t = np.linspace(0.01, 5.99, 97)
    ahead, behind = trajectory.sample(t + h), trajectory.sample(t - h)
    here = trajectory.sample(t)
    np.testing.assert_allclose(
        here.velocity, (ahead.position - behind.position) / (2 * h), atol=1e-6
    )
    np.testing.assert_allclose(
        here.acceleration, (ahead.velocity - behind.velocity) / (2 * h), atol=1e-6
    )


def test_two_waypoints_give_the_rest_to_rest_polynomial():
    start, end = np.array([1.0, -2.0, -1.0]), np.array([4.0, 2.0, -3.0])
    trajectory = min_snap([start, end], [0.5, 3.0])
    t = np.linspace(0.5, 3.0, 51)
    tau = (t - 0.5) / 2.5
    shape = 35 * tau**4 - 84 * tau**5 + 70 * tau**6 - 20 * tau**7
    np.testing.assert_allclose(
        trajectory.derivative(t, 0), start + np.outer(shape, end - start), atol=TOL
    )
    rate = (140 * tau**3 - 420 * tau**4 + 420 * tau**5 - 140 * tau**6) / 2.5
    np.testing.assert_allclose(trajectory.derivative(t, 1), np.outer(rate, end - start), atol=TOL)


def test_matches_a_dense_kkt_solve(trajectory):
    # Independent route: the KKT system of the same equality-constrained QP, solved densely.
    durations = np.diff(TIMES)
    for axis in range(3):
        cost, constraints, rhs = _qp_matrices(POINTS[:, axis], durations)
        p, a = cost.toarray(), constraints.toarray()
        kkt = np.block([[p, a.T], [a, np.zeros((len(a), len(a)))]])
        solution = np.linalg.solve(kkt, np.concatenate([np.zeros(len(p)), rhs]))[: len(p)]
        np.testing.assert_allclose(trajectory.coefficients[axis].ravel(), solution, atol=1e-6)


def test_no_feasible_perturbation_lowers_the_snap(trajectory):
    durations = np.diff(TIMES)
    best = trajectory.snap_cost()
    rng = np.random.default_rng(7)
    for axis in range(3):
        _, constraints, _ = _qp_matrices(POINTS[:, axis], durations)
        null = scipy.linalg.null_space(constraints.toarray())
        assert null.shape[1] == 2 * len(durations) - 2  # 8M unknowns, 6M + 2 equalities
        for _ in range(5):
            perturbed = trajectory.coefficients.copy()
            direction = null @ rng.standard_normal(null.shape[1])
            perturbed[axis] += 1e-3 * direction.reshape(perturbed[axis].shape)
            # Feasible (same constraints) and strictly worse: the cost is a convex quadratic.
            assert snap_cost(perturbed, durations) > best


def test_snap_cost_of_rest_to_rest_closed_form():
    # integral_0^T (d^4/dt^4 (L s(t/T)))^2 dt = L^2 / T^7 integral_0^1 s''''(tau)^2 dtau
    #                                         = L^2 / T^7 * 100800 (s = 35 t^4 - ... - 20 t^7).
    trajectory = min_snap([(0, 0, 0), (2.0, 0, 0)], [0.0, 2.0])
    np.testing.assert_allclose(trajectory.snap_cost(), 4.0 / 2.0**7 * 100800, rtol=1e-9)


@pytest.mark.parametrize(
    ("points", "times", "match"),
    [
        ([(0, 0, 0)], [0.0], "K >= 2"),
        ([(0, 0), (1, 1)], [0.0, 1.0], "shape"),
        ([(0, 0, 0), (1, 0, 0)], [0.0, 1.0, 2.0], "times must have shape"),
        ([(0, 0, 0), (1, 0, 0)], [1.0, 1.0], "strictly increasing"),
        ([(0, 0, 0), (np.inf, 0, 0)], [0.0, 1.0], "finite"),
    ],
)
def test_bad_input(points, times, match):
    with pytest.raises(ValueError, match=match):
        min_snap(points, times)


def test_solver_failure_is_a_trajectory_error(monkeypatch):
    import rotoropt.references._min_snap as module

    def unsolved(self, **options):
        class Info:
            status_val, status, iter = -99, "made up", 0

        class Result:
            info, x = Info(), None

        return Result()

    monkeypatch.setattr(module.osqp.OSQP, "solve", unsolved)
    with pytest.raises(TrajectoryError, match="OSQP could not solve"):
        min_snap(POINTS, TIMES)
