"""The PID's anti-windup at the tilt disc and its tilt brake: hand-checkable cases on the
symbolic law, and flights that hold the tilt limit and still remove a steady error."""

import math

import casadi as ca
import numpy as np
import pytest

import rotoropt
from rotoropt.pid._gains import GAIN_NAMES, default_gains
from rotoropt.pid._law import controller_state_size, outer_update, state_slices
from rotoropt.pid._shapes import sqrt_p
from rotoropt.pid._tilt_guard import BRAKE_SHARE, roll_pitch_authority, tilt_brake

N = 4
SL = state_slices(N)
GAINS_DIR = rotoropt.__path__[0] + "/../studies/gains"
CENTER = (0.0, 0.0, -1.0)


@pytest.fixture(scope="module")
def hummingbird():
    model = rotoropt.Model(rotoropt.load_vehicle("hummingbird"))
    return model, default_gains(model)


def _named(gains):
    return {name: gains.vector()[k] for k, name in enumerate(GAIN_NAMES)}


def test_integrator_keeps_only_the_tangential_increment_at_the_tilt_disc(hummingbird):
    """Demand far north-east (tilt-saturated), measured velocity west: the velocity error
    has a component along the demand (outward: dropped) and one across it (kept). The new
    integral moves exactly by the increment's tangential part: nothing along the demand."""
    model, gains = hummingbird
    y, ref = ca.SX.sym("y", 12), ca.SX.sym("ref", 11)
    xc = ca.SX.sym("xc", controller_state_size(N))
    out = outer_update(y, ref, gains.vector(), model.vehicle.gravity, xc, N, 0.01)
    f = ca.Function("outer", [y, ref, xc], [out.state, out.velocity_ref, out.acceleration_ref])
    measured = np.zeros(12)
    measured[4] = -1.0  # body = NED at zero attitude: 1 m/s west
    reference = np.zeros(11)
    reference[0:2] = [60.0, 80.0]
    state = np.zeros(controller_state_size(N))
    state[SL["vel_int"]] = [0.1, -0.2, 0.0]
    new, v_ref, acc = (np.asarray(v, dtype=float).ravel() for v in f(measured, reference, state))
    tilt = math.atan(np.linalg.norm(acc[:2]) / (model.vehicle.gravity - acc[2]))
    assert math.isclose(tilt, gains["max_tilt"], rel_tol=1e-9)  # saturated
    increment = gains["vel_i_x"] * (v_ref[:2] - measured[3:5]) * 0.01
    u = acc[:2] / np.linalg.norm(acc[:2])  # the demand's direction (the limit only scales it)
    t = np.array([-u[1], u[0]])
    assert increment @ u > 0 and abs(increment @ t) > 1e-4  # outward and tangential parts
    moved = new[SL["vel_int"]][:2] - state[SL["vel_int"]][:2]
    # 1e-15: rounding of m/s^2 values of order 1e-2.
    np.testing.assert_allclose(moved, (increment @ t) * t, rtol=0, atol=1e-15)


def test_brake_is_idle_in_hover_and_stops_the_tilt_at_the_limit(hummingbird):
    model, gains = hummingbird
    g = _named(gains)
    limit = gains["max_tilt"]
    command = np.array([2.0, 1.0])  # rad/s of (phi', theta')

    def brake(phi, theta, rates, authority=50.0):
        return np.asarray(tilt_brake(ca.DM(command), phi, theta, ca.DM(rates), authority, g))

    # Level and at rest: the full margin is available; the command passes unchanged.
    np.testing.assert_array_equal(brake(0.0, 0.0, [0, 0, 0]).ravel(), command)
    # At the limit (pure roll) and at rest: the tilt may not grow, only turn or shrink.
    out = brake(limit, 0.0, [0, 0, 0]).ravel()
    # 1e-10: the brake's 1e-12 regularisers of sin(tilt) and |n|^2, times rad/s commands.
    assert abs(out[0]) < 1e-10 and out[1] == command[1]  # pitch at phi = limit: tangential
    shrink = np.asarray(tilt_brake(ca.DM([-2.0, 0.0]), limit, 0.0, ca.DM.zeros(3), 50.0, g))
    assert shrink[0] == -2.0
    # 5 deg short of it, rolling at 1 rad/s: the allowed roll rate is the square-root P
    # law on the margin one rate-loop lag (1 / rate_p) ahead, by hand.
    phi = limit - math.radians(5)
    margin = math.radians(5) - 1.0 / gains["rate_p_roll"]
    expected = float(sqrt_p(margin, gains["att_p_roll"], BRAKE_SHARE * 50.0))
    out = brake(phi, 0.0, [1.0, 0, 0]).ravel()
    assert math.isclose(out[0], expected, rel_tol=1e-9) and out[0] < command[0]


def test_roll_pitch_authority_of_an_x_quad_by_hand(hummingbird):
    """Four rotors at the equal share of the thrust, each moved by the room to its nearer
    bound: M_x = room * sum |A_1i|, alpha = M_x / I_xx (the weaker axis)."""
    model, _ = hummingbird
    allocation = np.asarray(model.allocation)
    inertia = np.asarray(model.vehicle.inertia_matrix)
    upper = model.omega_max**2 * np.ones(N)
    lower = 0.05**2 * upper
    thrust = model.vehicle.mass * model.vehicle.gravity
    share = thrust / allocation[0].sum()
    room = min(share - lower[0], upper[0] - share)
    expected = min(
        room * np.abs(allocation[1]).sum() / inertia[0, 0],
        room * np.abs(allocation[2]).sum() / inertia[1, 1],
    )
    alpha = roll_pitch_authority(
        ca.DM(allocation), ca.DM.ones(N), ca.DM(inertia), thrust, ca.DM(lower), ca.DM(upper)
    )
    assert math.isclose(float(alpha), expected, rel_tol=1e-12)


@pytest.mark.parametrize("name", ["crazyflie", "hummingbird"])
@pytest.mark.parametrize("which", ["default", "tuned"])
def test_two_metre_step_holds_the_tilt_limit(name, which):
    """The held-out 2 m step (studies/tune_pid_checks.py) asks for the full tilt. Before the
    brake the tuned gains reached 36.7 deg (Crazyflie) and 38.2 deg (hummingbird) against
    35 deg: the attitude overshot the set point. Now the measured tilt stays within 0.1 deg
    of the limit: the brake's rate-loop model leaves out the motors' lag and the rate
    integrator (measured peaks 34.6-34.97 deg)."""
    model = rotoropt.Model(rotoropt.load_vehicle(name))
    gains = rotoropt.default_gains(model)
    if which == "tuned":
        gains = rotoropt.pid.load_gains(f"{GAINS_DIR}/{name}-tuned.toml")
    step = rotoropt.references.step((2.0, 0.0, -1.0), start=CENTER)
    flight = rotoropt.fly(model, step, gains=gains, duration=3.0)
    tilt = np.arccos(np.cos(flight["phi"]) * np.cos(flight["theta"]))
    limit = gains["max_tilt"]
    assert limit - math.radians(1.0) < np.max(tilt) <= limit + math.radians(0.1)


def test_integrator_removes_a_steady_wind_after_a_saturated_step(hummingbird):
    """A 2 m step (tilt-saturated at first) into 4 m/s of steady wind, which the drag
    feed-forward does not know. Without the velocity integrator (vel_i = 0) the P loops hold
    a constant offset. With it, frozen only while it would push further out of the tilt
    disc, the offset decays to zero at the slowest root of the linear cascade (position P
    ``kp``, velocity PI ``kv``, ``ki``, the inner loops taken as instantaneous):
    ``s^3 + kv s^2 + (kv kp + ki) s + ki kp`` (0.199 1/s for the hummingbird)."""
    model, _ = hummingbird
    gains = rotoropt.default_gains(model)
    step = rotoropt.references.step((2.0, 0.0, -1.0), start=CENTER)
    wind = rotoropt.Disturbances(wind=(0.0, 4.0, 0.0))

    def errors(g):
        flight = rotoropt.fly(model, step, gains=g, duration=20.0, disturbances=wind)
        return [flight.position_error[np.searchsorted(flight.time, t)] for t in (10.0, 15.0, 19.9)]

    held = errors(gains.with_values(vel_i_x=0.0, vel_i_y=0.0, vel_i_z=0.0))
    assert held[0] > 0.05 and math.isclose(held[0], held[2], rel_tol=1e-3)  # a steady offset
    kp, kv, ki = gains["pos_p_y"], gains["vel_p_y"], gains["vel_i_y"]
    slowest = -max(np.roots([1.0, kv, kv * kp + ki, ki * kp]).real)
    e10, e15, e20 = errors(gains)
    # 3 %: the rate of decay of the cascade model, which leaves out the inner loops' lag and
    # the rotor drag's damping (measured: 1 % off).
    assert math.isclose(math.log(e10 / e15) / 5.0, slowest, rel_tol=0.03)
    assert e20 < 0.05 * held[2]
