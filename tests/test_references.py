"""References: analytic feed-forward equals the numerical derivative; shapes of the paths."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import rotoropt
from rotoropt.references import REFERENCE_FIELDS, circle, figure_eight, helix, hold, step, waypoints

# Central differences with h = 1e-5 s: truncation error h^2/6 |p'''| (below 1e-7 for these
# paths, |p'''| < 1e3) plus rounding eps |p| / h ~ 1e-10; 1e-6 leaves a margin for both.
H = 1e-5
FD_TOL = 1e-6


def _check_feed_forward(reference, t, *, tol=FD_TOL):
    here = reference.sample(t)
    ahead, behind = reference.sample(t + H), reference.sample(t - H)
    velocity = (ahead.position - behind.position) / (2 * H)
    acceleration = (ahead.velocity - behind.velocity) / (2 * H)
    yaw_change = np.angle(np.exp(1j * (ahead.yaw - behind.yaw)))  # unwrap across +-pi
    scale = 1.0 + np.max(np.abs(here.position))
    np.testing.assert_allclose(here.velocity, velocity, atol=tol * scale)
    np.testing.assert_allclose(here.acceleration, acceleration, atol=tol * scale)
    np.testing.assert_allclose(here.yaw_rate, yaw_change / (2 * H), atol=tol * scale)
    assert np.all(here.yaw > -np.pi) and np.all(here.yaw <= np.pi)


@pytest.mark.parametrize(
    "reference",
    [
        circle(2.0, 5.0),
        circle(2.0, 5.0, yaw="path", ramp=1.5),
        figure_eight(3.0, 8.0),
        figure_eight(3.0, 8.0, yaw="path", center=(1, 2, -5)),
        helix(1.5, 4.0, 0.5),
        helix(1.5, 4.0, -0.3, yaw="path", ramp=0.7),
    ],
    ids=lambda r: r.name,
)
def test_curve_feed_forward_is_the_derivative(reference):
    # Includes t < 0 (at rest), the ramp and its end, and the steady part.
    t = np.linspace(-1.0, 12.0, 157)
    _check_feed_forward(reference, t)


def test_ramp_starts_at_rest_with_finite_acceleration():
    reference = circle(2.0, 5.0, center=(1.0, -1.0, -3.0))
    start = reference.sample(np.array([0.0]))
    np.testing.assert_allclose(start.position[0], [3.0, -1.0, -3.0])
    # The quintic ramp makes speed and acceleration start at exactly 0.
    np.testing.assert_array_equal(start.velocity, 0.0)
    np.testing.assert_array_equal(start.acceleration, 0.0)


def test_ramp_zero_starts_at_full_speed():
    reference = circle(2.0, 5.0, ramp=0.0)
    t = np.linspace(1e-3, 6.0, 50)
    samples = reference.sample(t)
    speed = np.linalg.norm(samples.velocity, axis=1)
    np.testing.assert_allclose(speed, 2 * np.pi * 2.0 / 5.0, rtol=1e-12)
    _check_feed_forward(reference, t)


@settings(max_examples=40, deadline=None)
@given(
    radius=st.floats(0.1, 50.0),
    period=st.floats(1.0, 60.0),
    # No ramp, or one of at least 0.1 period: the finite-difference error grows as ramp^-4.
    ramp_periods=st.one_of(st.just(0.0), st.floats(0.1, 2.0)),
)
def test_circle_radius_period_and_speed(radius, period, ramp_periods):
    ramp = ramp_periods * period
    center = np.array([1.0, -2.0, -4.0])
    reference = circle(radius, period, center=center, ramp=ramp)
    t = ramp + np.linspace(0.0, 2 * period, 41)[1:]
    samples = reference.sample(t)
    offset = samples.position - center
    # Round-off of cos/sin times the radius.
    np.testing.assert_allclose(np.linalg.norm(offset, axis=1), radius, rtol=1e-12)
    np.testing.assert_allclose(offset[:, 2], 0.0, atol=1e-12)
    # Steady after the ramp: one lap per period, speed 2 pi r / T, centripetal acceleration.
    later = reference.sample(t + period)
    np.testing.assert_allclose(later.position, samples.position, atol=1e-9 * radius)
    omega = 2 * np.pi / period
    np.testing.assert_allclose(np.linalg.norm(samples.velocity, axis=1), radius * omega, rtol=1e-9)
    np.testing.assert_allclose(samples.acceleration, -(omega**2) * offset, atol=1e-9 * radius)
    # From just after t = 0: with ramp = 0 the velocity jumps there. Looser than FD_TOL:
    # |p'''| reaches r omega^3 ~ 1e4 here (r = 50 m, T = 1 s), so h^2/6 |p'''| ~ 2e-6.
    _check_feed_forward(reference, np.linspace(0.01 * period, ramp + period, 23), tol=1e-5)


def test_circle_turns_clockwise_from_north_to_east():
    reference = circle(1.0, 4.0, center=(0, 0, 0), ramp=0.0)
    quarter = reference.sample(np.array([1.0])).position[0]
    np.testing.assert_allclose(quarter, [0.0, 1.0, 0.0], atol=1e-12)


def test_path_yaw_faces_the_velocity():
    for reference in (circle(2.0, 5.0, yaw="path"), figure_eight(2.0, 6.0, yaw="path")):
        samples = reference.sample(np.linspace(0.5, 15.0, 60))
        heading = np.arctan2(samples.velocity[:, 1], samples.velocity[:, 0])
        np.testing.assert_allclose(np.angle(np.exp(1j * (samples.yaw - heading))), 0, atol=1e-9)


def test_figure_eight_extent_and_period():
    reference = figure_eight(3.0, 8.0, center=(0, 0, -2), ramp=0.0)
    samples = reference.sample(np.linspace(0.0, 8.0, 4001))
    x, y = samples.position[:, 0], samples.position[:, 1]
    # A 4001-point grid resolves the extrema to (2 pi / 4000)^2 / 2 relative.
    np.testing.assert_allclose([x.max(), -x.min()], 3.0, rtol=1e-5)
    np.testing.assert_allclose([y.max(), -y.min()], 1.5, rtol=1e-5)
    np.testing.assert_allclose(samples.position[[0, 2000, 4000]], [[0, 0, -2]] * 3, atol=1e-12)


def test_helix_climbs_at_its_rate():
    reference = helix(1.0, 4.0, 0.5, center=(0, 0, -1))
    samples = reference.sample(np.array([10.0, 14.0]))
    np.testing.assert_allclose(samples.velocity[:, 2], -0.5, rtol=1e-12)
    # One period later: same horizontal point, 0.5 m/s * 4 s higher.
    np.testing.assert_allclose(samples.position[1] - samples.position[0], [0, 0, -2.0], atol=1e-12)


def test_hold_and_step():
    t = np.array([0.0, 0.99, 1.0, 3.0])
    samples = hold((1, 2, -3), yaw=0.5).sample(t)
    np.testing.assert_array_equal(samples.position, [[1, 2, -3]] * 4)
    np.testing.assert_array_equal(samples.as_array()[:, 3:9], 0.0)
    reference = step((1, 0, -2), start=(0, 0, -1), yaw=np.pi / 2, start_yaw=0.0, at=1.0)
    assert reference.name == "step"
    assert reference.step_from == (0, 0, -1) and reference.step_to == (1, 0, -2)
    samples = reference.sample(t)
    np.testing.assert_array_equal(samples.position, [[0, 0, -1]] * 2 + [[1, 0, -2]] * 2)
    np.testing.assert_array_equal(samples.yaw, [0, 0, np.pi / 2, np.pi / 2])
    np.testing.assert_array_equal(samples.velocity, 0.0)
    assert hold().step_to is None and circle(1, 2).step_from is None


def test_as_array_columns():
    samples = helix(1.0, 4.0, 0.5, yaw="path").sample(np.linspace(0, 5, 7))
    table = samples.as_array()
    assert table.shape == (7, len(REFERENCE_FIELDS)) == (7, 11)
    np.testing.assert_array_equal(table[:, 0:3], samples.position)
    np.testing.assert_array_equal(table[:, 3:6], samples.velocity)
    np.testing.assert_array_equal(table[:, 6:9], samples.acceleration)
    np.testing.assert_array_equal(table[:, 9], samples.yaw)
    np.testing.assert_array_equal(table[:, 10], samples.yaw_rate)


def test_waypoint_steps():
    reference = waypoints([(0, 0, -1), (1, 0, -1), (1, 1, -2)], times=(0.0, 2.0, 5.0))
    samples = reference.sample(np.array([-1.0, 1.9, 2.0, 4.9, 5.0, 9.0]))
    np.testing.assert_array_equal(
        samples.position, [(0, 0, -1)] * 2 + [(1, 0, -1)] * 2 + [(1, 1, -2)] * 2
    )
    default = waypoints([(0, 0, 0), (1, 0, 0)])
    assert default.times == (0.0, 5.0)


def test_waypoint_segments_at_constant_speed():
    points = [(0, 0, -1), (3, 0, -1), (3, 4, -1)]
    reference = waypoints(points, speed=2.0)
    assert reference.times == (0.0, 1.5, 3.5)
    t = np.array([0.5, 1.0, 2.0, 3.0])  # away from the corners
    samples = reference.sample(t)
    np.testing.assert_allclose(np.linalg.norm(samples.velocity, axis=1), 2.0, rtol=1e-12)
    _check_feed_forward(reference, t)
    end = reference.sample(np.array([3.5, 10.0]))
    np.testing.assert_allclose(end.position, [points[-1]] * 2)
    np.testing.assert_array_equal(end.velocity, 0.0)


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: circle(-1.0, 5.0), "radius"),
        (lambda: circle(1.0, 0.0), "period"),
        (lambda: circle(1.0, 5.0, ramp=-1), "ramp"),
        (lambda: circle(1.0, 5.0, ramp=1e-300), "ramp"),
        (lambda: circle(1.0, 5.0, center=(0, 0)), "center"),
        (lambda: circle(1.0, 5.0, yaw="north"), "yaw"),
        (lambda: figure_eight(0.0, 5.0), "size"),
        (lambda: hold((0, 0, np.nan)), "position"),
        (lambda: step((1, 2)), "target"),
        (lambda: waypoints([(0, 0, 0), (1, 0, 0)], times=(1, 1)), "increasing"),
        (lambda: waypoints([(0, 0, 0), (1, 0, 0)], times=(0, 1), speed=1), "not both"),
        (lambda: waypoints([(0, 0)]), "shape"),
    ],
)
def test_bad_arguments_are_named(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_public_names():
    assert rotoropt.references.circle is circle
    assert rotoropt.references.ReferenceSamples is rotoropt.references.ReferenceSamples
