"""Frames and attitude kinematics: R_nb, the elementary rotations, W(phi, theta), skew."""

import math

import casadi as ca
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from rotoropt.physics import (
    euler_rates_matrix,
    rot_x,
    rot_y,
    rot_z,
    rotation_body_from_inertial,
    rotation_inertial_from_body,
    skew,
    wrap_angle,
)

# Angles away from gimbal lock (|theta| < 89 deg), where W is finite.
ANGLE = st.floats(-math.pi, math.pi, allow_nan=False)
PITCH = st.floats(-1.55, 1.55, allow_nan=False)
RATE = st.floats(-10.0, 10.0, allow_nan=False)

# Products of a few sines and cosines: exact up to a few ulps of 1.
ROUNDING = 1e-13


def _num(expr) -> np.ndarray:
    return np.asarray(ca.DM(expr), dtype=float)


def _conventions_matrix(phi, theta, psi) -> np.ndarray:
    """R_nb typed from CONVENTIONS.md, an independent oracle."""
    sf, cf = math.sin(phi), math.cos(phi)
    st_, ct = math.sin(theta), math.cos(theta)
    sp, cp = math.sin(psi), math.cos(psi)
    return np.array(
        [
            [ct * cp, ct * sp, -st_],
            [sf * st_ * cp - cf * sp, sf * st_ * sp + cf * cp, sf * ct],
            [cf * st_ * cp + sf * sp, cf * st_ * sp - sf * cp, cf * ct],
        ]
    )


@settings(max_examples=60, deadline=None)
@given(ANGLE, PITCH, ANGLE)
def test_rotation_is_orthonormal_with_det_one(phi, theta, psi):
    r = _num(rotation_body_from_inertial(phi, theta, psi))
    np.testing.assert_allclose(r @ r.T, np.eye(3), rtol=0, atol=ROUNDING)
    assert abs(np.linalg.det(r) - 1) < ROUNDING


@settings(max_examples=60, deadline=None)
@given(ANGLE, PITCH, ANGLE)
def test_rotation_is_product_of_elementary_rotations_and_matches_conventions(phi, theta, psi):
    r = _num(rotation_body_from_inertial(phi, theta, psi))
    product = _num(rot_x(phi)) @ _num(rot_y(theta)) @ _num(rot_z(psi))
    np.testing.assert_allclose(r, product, rtol=0, atol=ROUNDING)
    np.testing.assert_allclose(r, _conventions_matrix(phi, theta, psi), rtol=0, atol=ROUNDING)
    np.testing.assert_allclose(
        _num(rotation_inertial_from_body(phi, theta, psi)), r.T, rtol=0, atol=0
    )


def test_elementary_rotations_are_frame_rotations():
    # Yaw 90 deg: the nose points east, so north (inertial x) is on the body's left (-b2).
    np.testing.assert_allclose(
        _num(rot_z(math.pi / 2)) @ [1, 0, 0], [0, -1, 0], rtol=0, atol=ROUNDING
    )
    # Pitch 90 deg nose up turns b1 towards -z (up), so inertial +z (down) is along -b1.
    np.testing.assert_allclose(
        _num(rot_y(math.pi / 2)) @ [0, 0, 1], [-1, 0, 0], rtol=0, atol=ROUNDING
    )
    # Roll 90 deg right wing down: b2 points down, so inertial +z is along +b2.
    np.testing.assert_allclose(
        _num(rot_x(math.pi / 2)) @ [0, 0, 1], [0, 1, 0], rtol=0, atol=ROUNDING
    )


@settings(max_examples=40, deadline=None)
@given(ANGLE, PITCH, ANGLE, RATE, RATE, RATE)
def test_euler_rates_matrix_is_consistent_with_the_derivative_of_r(phi, theta, psi, p, q, r):
    # Along any motion, d/dt R_nb = -skew(omega) R_nb with omega the body rates, and
    # d/dt R_nb = dR/d(euler) @ euler_dot; W must make the two agree.
    euler = ca.SX.sym("euler", 3)
    omega = ca.SX.sym("omega", 3)
    rot = rotation_body_from_inertial(euler[0], euler[1], euler[2])
    euler_dot = euler_rates_matrix(euler[0], euler[1]) @ omega
    chain = ca.reshape(ca.jtimes(ca.vec(rot), euler, euler_dot), 3, 3)
    kinematic = -skew(omega) @ rot
    f = ca.Function("f", [euler, omega], [chain, kinematic])
    chain_num, kinematic_num = (np.asarray(v) for v in f([phi, theta, psi], [p, q, r]))
    # Entries are rates of order |omega| / cos(theta) <= 10 / cos(1.55) ~ 500 rad/s:
    # allow rounding of that size.
    scale = max(1.0, np.abs(chain_num).max())
    np.testing.assert_allclose(chain_num, kinematic_num, rtol=0, atol=1e-13 * scale)


def test_euler_rates_matrix_at_level_and_tilted():
    np.testing.assert_allclose(_num(euler_rates_matrix(0.0, 0.0)), np.eye(3), atol=0)
    # Roll 30 deg, pitch 45 deg, a pure yaw body rate r = 1 rad/s: from W's third column,
    # phi_dot = cos(phi) tan(theta), theta_dot = -sin(phi), psi_dot = cos(phi)/cos(theta).
    phi, theta = math.radians(30), math.radians(45)
    rates = _num(euler_rates_matrix(phi, theta)) @ [0, 0, 1]
    expected = [math.cos(phi) * math.tan(theta), -math.sin(phi), math.cos(phi) / math.cos(theta)]
    np.testing.assert_allclose(rates, expected, rtol=ROUNDING)


@settings(max_examples=30, deadline=None)
@given(st.lists(RATE, min_size=6, max_size=6))
def test_skew_is_the_cross_product(values):
    a, b = np.array(values[:3]), np.array(values[3:])
    # Products of numbers up to 10: rounding of order 100 ulps of 1.
    np.testing.assert_allclose(_num(skew(a)) @ b, np.cross(a, b), rtol=0, atol=1e-13)


@given(st.floats(-1e3, 1e3, allow_nan=False))
def test_wrap_angle_is_the_same_angle_in_the_half_open_turn(angle):
    wrapped = wrap_angle(angle)
    assert -math.pi <= wrapped <= math.pi  # (-pi, pi] within one rounding at the ends
    # The same direction: 1e-12 rad covers the round-off of 2 pi k for |angle| <= 1e3.
    assert math.isclose(math.cos(wrapped), math.cos(angle), abs_tol=1e-12)
    assert math.isclose(math.sin(wrapped), math.sin(angle), abs_tol=1e-12)
    if abs(angle) < math.pi - 1e-12:
        assert wrapped == angle  # inside: unchanged, bit for bit


def test_wrap_angle_agrees_on_numbers_arrays_and_casadi():
    angles = np.array([-3 * math.pi, -math.pi, 0.0, math.pi, 1.5 * math.pi, 10.0])
    expected = [math.pi, math.pi, 0.0, math.pi, -0.5 * math.pi, 10.0 - 4 * math.pi]
    np.testing.assert_allclose(wrap_angle(angles), expected, atol=1e-15)
    symbol = ca.SX.sym("a")
    function = ca.Function("wrap", [symbol], [wrap_angle(symbol)])
    np.testing.assert_array_equal(np.asarray(function(angles)).ravel(), wrap_angle(angles))
    # The derivative of a wrap is 1 (away from the jump), which the NMPC's gradients use.
    slope = ca.Function("slope", [symbol], [ca.jacobian(wrap_angle(symbol), symbol)])
    assert float(slope(2.0)) == 1.0
