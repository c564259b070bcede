"""The cascaded PID's pieces as CasADi Functions: signs, exact inversions, limits, anti-windup."""

import math

import casadi as ca
import numpy as np
import pytest

import rotoropt
from rotoropt.physics import wrap_angle
from rotoropt.pid._gains import default_gains
from rotoropt.pid._law import (
    _attitude_rate_feedforward,
    controller_state_size,
    inner_update,
    outer_update,
    speed_loop_voltage,
    state_slices,
)

N = 4
SL = state_slices(N)


@pytest.fixture(scope="module")
def setup():
    model = rotoropt.Model(rotoropt.load_vehicle("hummingbird"))
    gains = default_gains(model)
    y, ref = ca.SX.sym("y", 12), ca.SX.sym("ref", 11)
    g, xc = ca.SX.sym("g", gains.vector().size), ca.SX.sym("xc", controller_state_size(N))
    gravity = model.vehicle.gravity
    outer = outer_update(y, ref, g, gravity, xc, N, 0.01)
    f_outer = ca.Function(
        "outer", [y, ref, g, xc], [outer.state, outer.velocity_ref, outer.acceleration_ref]
    )
    health = ca.SX.sym("h", N)
    upper = model.omega_max**2
    inner = inner_update(
        y,
        g,
        xc,
        ca.DM(model.allocation),
        health,
        model.vehicle.mass,
        gravity,
        ca.DM(model.vehicle.inertia_matrix),
        0.05**2 * upper,
        upper,
        0.002,
    )
    f_inner = ca.Function(
        "inner",
        [y, g, xc, health],
        [
            inner.state,
            inner.omega_cmd,
            inner.attitude_ref,
            inner.rate_ref,
            inner.thrust_ref,
            inner.moment_ref,
            inner.saturated,
        ],
    )
    return model, gains, f_outer, f_inner


def _np(values):
    return [np.asarray(v, dtype=float).ravel() for v in values]


def _hover_state(model):
    xc = np.zeros(controller_state_size(N))
    xc[SL["omega_cmd"]] = rotoropt.analysis.hover_rotor_speeds(model)
    return xc


@pytest.mark.parametrize(
    ("angle", "wrapped"),
    [
        (0.0, 0.0),
        (math.pi, math.pi),
        (-math.pi, math.pi),
        (1.5 * math.pi, -0.5 * math.pi),
        (-3.5 * math.pi, 0.5 * math.pi),
        (7.0, 7.0 - 2 * math.pi),
    ],
)
def test_wrap_angle_to_half_open_interval(angle, wrapped):
    # Rounding of the 2 pi shift: a few ulps of 2 pi.
    assert math.isclose(float(wrap_angle(ca.DM(angle))), wrapped, abs_tol=1e-12)


def test_hover_is_an_equilibrium_of_the_controller(setup):
    model, gains, f_outer, f_inner = setup
    y, ref = np.zeros(12), np.zeros(11)
    xc, v_ref, acc = _np(f_outer(y, ref, gains.vector(), _hover_state(model)))
    assert np.all(v_ref == 0) and np.all(acc == 0)
    xc, omega, att, rates, thrust, moment, sat = _np(f_inner(y, gains.vector(), xc, np.ones(N)))
    # Thrust = weight exactly; the allocation reproduces the hover speeds to its regularisation.
    assert math.isclose(thrust[0], model.vehicle.weight, rel_tol=1e-14)
    np.testing.assert_allclose(omega, rotoropt.analysis.hover_rotor_speeds(model), rtol=1e-8)
    assert np.all(att == 0) and np.all(rates == 0) and sat[0] == 0


def test_acceleration_north_pitches_nose_down_east_rolls_right(setup):
    model, gains, f_outer, f_inner = setup
    g = model.vehicle.gravity
    for acc, (phi, theta) in (
        ([2.0, 0, 0], (0.0, -math.atan(2 / g))),
        ([0, 2.0, 0], (math.atan(2 / g), 0.0)),
    ):
        xc = _hover_state(model)
        xc[SL["acc_des"]] = acc
        _, _, att, _, thrust, _, _ = _np(f_inner(np.zeros(12), gains.vector(), xc, np.ones(N)))
        # Exact ZYX inversion of the thrust direction: equal to rounding.
        np.testing.assert_allclose(att[:2], [phi, theta], atol=1e-14)


def test_heading_rotates_the_horizontal_acceleration(setup):
    model, gains, f_outer, f_inner = setup
    y = np.zeros(12)
    y[8] = math.pi / 2  # facing east: a northward acceleration is a roll to the left
    xc = _hover_state(model)
    xc[SL["acc_des"]] = [2.0, 0, 0]
    xc[SL["yaw_ref"]] = math.pi / 2
    _, _, att, _, _, _, _ = _np(f_inner(y, gains.vector(), xc, np.ones(N)))
    assert att[0] < -0.1 and abs(att[1]) < 1e-12


def test_thrust_compensates_the_measured_tilt(setup):
    model, gains, f_outer, f_inner = setup
    y = np.zeros(12)
    y[6] = 0.3
    _, _, _, _, thrust, _, _ = _np(f_inner(y, gains.vector(), _hover_state(model), np.ones(N)))
    assert math.isclose(thrust[0], model.vehicle.weight / math.cos(0.3), rel_tol=1e-14)


def test_moment_includes_gyroscopic_term(setup):
    model, gains, f_outer, f_inner = setup
    y = np.zeros(12)
    y[9:12] = [1.0, -2.0, 0.5]
    xc = _hover_state(model)
    xc[SL["rate_prev"]] = y[9:12]  # no derivative kick
    _, _, _, rate_ref, _, moment, _ = _np(f_inner(y, gains.vector(), xc, np.ones(N)))
    inertia = model.vehicle.inertia_matrix
    k = np.array([gains["rate_p_roll"], gains["rate_p_pitch"], gains["rate_p_yaw"]])
    alpha = k * (rate_ref - y[9:12])
    expected = inertia @ alpha + np.cross(y[9:12], inertia @ y[9:12])
    np.testing.assert_allclose(moment, expected, rtol=1e-12, atol=1e-15)


def test_speed_and_tilt_limits(setup):
    model, gains, f_outer, f_inner = setup
    ref = np.zeros(11)
    ref[0:3] = [100.0, 50.0, -100.0]
    xc, v_ref, acc = _np(f_outer(np.zeros(12), ref, gains.vector(), _hover_state(model)))
    assert math.isclose(np.linalg.norm(v_ref[:2]), gains["max_speed_xy"], rel_tol=1e-9)
    assert math.isclose(v_ref[2], -gains["max_climb"], rel_tol=1e-12)
    g = model.vehicle.gravity
    tilt = math.atan(np.linalg.norm(acc[:2]) / (g - acc[2]))
    assert math.isclose(tilt, gains["max_tilt"], rel_tol=1e-9)
    assert math.isclose(acc[2], -gains["max_accel_up"], rel_tol=1e-12)


def test_jerk_feedforward_does_not_push_past_the_tilt_limit(setup):
    """At the tilt limit the stored jerk feed-forward is the rate of the *limited* set point:
    it may turn the horizontal acceleration but not grow the combined tilt
    ``acos(cos phi cos theta) = atan(|a_xy| / (g - a_z))``. A reference acceleration that
    grows northward at 50 m/s^3 would, unprojected, ask for tilt growing at ~2 rad/s."""
    model, gains, f_outer, f_inner = setup
    ref = np.zeros(11)
    ref[0] = 100.0
    ref[6:9] = [20.0, 5.0, 0.0]
    xc = _hover_state(model)
    xc[SL["acc_ff_prev"]] = ref[6:9] - [0.5, -0.2, 0.0]  # jerk (50, -20, 0) m/s^3
    xc, _, acc = _np(f_outer(np.zeros(12), ref, gains.vector(), xc))
    g = model.vehicle.gravity
    tilt = lambda a: math.atan(np.linalg.norm(a[:2]) / (g - a[2]))  # noqa: E731
    assert math.isclose(tilt(acc), gains["max_tilt"], rel_tol=1e-9)
    jerk = xc[SL["jerk_ff"]]
    h = 1e-6  # s; the tilt of acc + h jerk moves by O(h^2) only (1e-12 rad)
    assert abs(tilt(acc + h * jerk) - tilt(acc)) < 1e-10
    assert np.linalg.norm(jerk) > 1.0  # the direction still turns


def test_held_set_point_moves_on_with_its_feedforwards(setup):
    """Between outer updates the inner loop advances the acceleration set point along the
    stored jerk (within the limits) and the yaw along the yaw-rate feed-forward, so the
    attitude set point it tracks agrees with the rate feed-forward it adds: the attitude
    reference of the next inner tick equals this tick's plus ``rate_ff * period`` to
    first order (the rate feed-forward is the inversion's exact directional derivative)."""
    model, gains, f_outer, f_inner = setup
    ref = np.zeros(11)
    ref[6:9] = [2.0, -1.0, 0.0]  # m/s^2, well inside the tilt limit
    ref[10] = 0.3  # yaw-rate feed-forward, rad/s
    xc = _hover_state(model)
    xc[SL["acc_ff_prev"]] = ref[6:9] - [0.01, 0.02, 0.0]  # jerk (1, 2, 0) m/s^3
    xc = _np(f_outer(np.zeros(12), ref, gains.vector(), xc))[0]
    health = np.ones(N)
    first = _np(f_inner(np.zeros(12), gains.vector(), xc, health))
    second = _np(f_inner(np.zeros(12), gains.vector(), first[0], health))
    period = 0.002  # the fixture's inner period (s)
    assert np.allclose(
        first[0][SL["acc_des"]], xc[SL["acc_des"]] + xc[SL["jerk_ff"]] * period, atol=1e-12
    )
    assert math.isclose(first[0][SL["yaw_ref"]][0], xc[SL["yaw_ref"]][0] + 0.3 * period)
    # Attitude references (roll, pitch) one tick apart against the feed-forward: the
    # difference is second order in the 2 ms step (about |d2 attitude / da2| |j|^2 dt^2,
    # below 1e-7 rad here) against a move of about 4e-4 rad; the held set point would
    # have given a move of exactly 0.
    move = second[2][:2] - first[2][:2]
    rate_ff = _attitude_rate_feedforward(
        xc[SL["acc_des"]], 0.0, model.vehicle.gravity, xc[SL["jerk_ff"]]
    )
    assert np.linalg.norm(move) > 1e-4
    assert np.allclose(move, np.asarray(rate_ff, float).ravel() * period, atol=1e-7)


def test_saturated_integrators_do_not_wind_up(setup):
    model, gains, f_outer, f_inner = setup
    ref = np.zeros(11)
    ref[0] = 100.0  # tilt-saturating demand northward
    xc = _hover_state(model)
    for _ in range(200):
        xc = _np(f_outer(np.zeros(12), ref, gains.vector(), xc))[0]
    assert np.all(xc[SL["vel_int"]] == 0)
    ref[0] = 0.05  # small demand: integrates, within its limit
    for _ in range(2000):
        xc = _np(f_outer(np.zeros(12), ref, gains.vector(), xc))[0]
    assert 0 < xc[SL["vel_int"]][0] <= gains["int_limit_xy"] * (1 + 1e-12)


def test_speed_loop_voltage_is_clipped():
    hold, slope = ca.DM([5.0, 5.0]), ca.DM([0.02, 0.02])
    v = speed_loop_voltage(ca.DM([400.0, 400.0]), ca.DM([0.0, 800.0]), 2.0, hold, slope, 12.6)
    np.testing.assert_allclose(np.asarray(v).ravel(), [12.6, 0.0])


def test_attitude_rate_feedforward_is_the_derivative_of_the_inversion():
    """The feed-forward is d/dt of the roll/pitch inversion along the jerk: compare with a
    central difference of the inversion itself (step 1e-6 s: truncation ~1e-12 against a
    curvature of order 1, rounding ~1e-10, so 1e-7 relative is safe)."""
    from rotoropt.pid._law import _attitude_for_acceleration, _attitude_rate_feedforward

    acc, psi, gravity = np.array([1.3, -0.7, -0.4]), 0.6, 9.81
    jerk = np.array([0.9, 1.4, -0.3])
    h = 1e-6
    plus = np.array([float(a) for a in _attitude_for_acceleration(acc + h * jerk, psi, gravity)])
    minus = np.array([float(a) for a in _attitude_for_acceleration(acc - h * jerk, psi, gravity)])
    expected = (plus - minus) / (2 * h)
    got = np.asarray(_attitude_rate_feedforward(acc, psi, gravity, jerk), dtype=float).ravel()
    np.testing.assert_allclose(got, expected, rtol=1e-7)


# ------------------------------------------------------- drag-aware feed-forward (issue 13)
@pytest.mark.parametrize(
    ("name", "forward", "heading", "yaw", "climb"),
    [
        ("hummingbird", 3.0, 0.0, 0.0, 0.0),
        ("hummingbird", 8.0, -2.0, 1.0, -0.5),
        ("hummingbird", 5.0, 0.5, 0.2, 1.0),
        ("crazyflie", 4.0, 2.5, -0.7, 0.3),
    ],
)
def test_drag_feedforward_matches_the_steady_flight_trim(name, forward, heading, yaw, climb):
    """In a steady straight flight the feed-forward's attitude and thrust are the trim's: an
    independent route (Newton on v_dot = omega_dot = 0 over roll, pitch and rotor speeds).
    The presets' rotors sit in the plane of the centre of mass, so the drag has no roll or
    pitch moment and the trim's rotor speeds are the allocation's equal share, as the
    feed-forward assumes. Tolerance: the feed-forward's Newton steps leave < 1e-7 rad at
    8 m/s on the hummingbird (23 deg of pitch); the trim converges to 1e-12 m/s^2."""
    from rotoropt.pid._feedforward import drag_feedforward

    model = rotoropt.Model(rotoropt.load_vehicle(name))
    trim = rotoropt.trim(model, forward=forward, heading=heading, yaw=yaw, climb=climb)
    velocity = trim.condition.ground_velocity
    out = drag_feedforward(model)(velocity, np.zeros(3), yaw, model.parameters.values, np.zeros(3))
    drag, thrust_acc, attitude, thrust, _ = _np(out)
    assert np.linalg.norm(drag) > 0.05  # the case is not trivially drag-free (m/s^2)
    np.testing.assert_allclose(attitude, [trim.roll, trim.pitch], rtol=0, atol=1e-7)
    np.testing.assert_allclose(thrust, trim.total_thrust, rtol=1e-7)
    # The thrust acceleration is the thrust direction: -b3 of the trim attitude times T/m.
    r_bn = np.asarray(rotoropt.physics.rotation_inertial_from_body(trim.roll, trim.pitch, yaw))
    expected = r_bn @ [0, 0, -trim.total_thrust / model.vehicle.mass] + [0, 0, 9.81]
    np.testing.assert_allclose(thrust_acc, expected, atol=1e-6 * 9.81)


def test_drag_feedforward_rate_is_the_derivative_along_the_reference():
    """``drag_rate`` (implicit-function theorem) against a central difference of ``drag``
    along ``velocity_rate``; the step 1e-4 m/s gives an O(h^2) error of ~1e-9 m/s^3. The
    rate is taken at the iterate before the last Newton step, so it carries that iterate's
    error, ~1e-5 relative at this 3.6 m/s point: tolerance 1e-4 relative."""
    from rotoropt.pid._feedforward import drag_feedforward

    model = rotoropt.Model(rotoropt.load_vehicle("hummingbird"))
    f, p = drag_feedforward(model), model.parameters.values
    v, a, rate, psi, h = (
        np.array([3.0, -2.0, 0.5]),
        np.array([1.0, 2.0, -0.5]),
        np.array([0.7, 1.1, -0.3]),
        0.4,
        1e-4,
    )
    analytic = _np(f(v, a, psi, p, rate))[4]
    numeric = (
        _np(f(v + h * rate, a, psi, p, rate))[0] - _np(f(v - h * rate, a, psi, p, rate))[0]
    ) / (2 * h)
    assert np.linalg.norm(analytic) > 0.1
    np.testing.assert_allclose(analytic, numeric, rtol=0, atol=1e-4 * np.linalg.norm(analytic))


def test_drag_feedforward_is_zero_without_aerodynamics():
    """A vehicle without [aero] has no drag: the thrust acceleration is the wanted one."""
    from rotoropt.pid._feedforward import drag_feedforward

    model = rotoropt.Model(rotoropt.load_vehicle("racer-5in"))
    a = np.array([1.0, -2.0, 0.5])
    out = _np(drag_feedforward(model)([5.0, 2.0, 1.0], a, 0.3, model.parameters.values, a))
    np.testing.assert_array_equal(out[0], 0.0)
    np.testing.assert_array_equal(out[1], a)
