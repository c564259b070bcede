"""Aerodynamic effects of the model: body drag, rotor H-force, wind; off by default.

Checks the forms of issue 3 (``D = -|v_air| diag(c) v_air``, ``H_i = -Omega_i k_h
[v_x, v_y, 0]_local``, ``v_air = v - R_nb wind``) with numbers worked out by hand.
"""

import dataclasses
import math
from importlib import resources

import casadi as ca
import numpy as np
import pytest
from conftest import without_diameter
from hypothesis import given, settings
from hypothesis import strategies as st

import rotoropt
from rotoropt.physics import body_drag
from rotoropt.physics._aero import magnitude
from rotoropt.vehicle import Aero

# |v| is sqrt(v . v) exactly (guarded only at v = 0): the drag is c |v| v to rounding.
# sqrt, three products and two sums each round once: a few 1e-16 relative; 1e-14 is ~50 ulp.
ROUNDING = 1e-14


def _wrench(model, state, omega, wind=(0.0, 0.0, 0.0)):
    force, moment, _, _ = model.wrench(state, omega, np.asarray(wind, float))
    return np.asarray(force).ravel(), np.asarray(moment).ravel()


def _state(u=0.0, v=0.0, w=0.0, psi=0.0, r=0.0):
    x = np.zeros(12)
    x[3:6] = u, v, w
    x[8] = psi
    x[11] = r
    return x


@pytest.fixture(scope="module")
def base():
    # No [aero] table, and no diameter: rotor torque k_torque Omega^2 whatever the airspeed
    # (momentum-theory torque is tested in tests/test_inflow.py).
    return without_diameter(rotoropt.load_vehicle("racer-5in"))


def test_off_by_default(base):
    model = rotoropt.Model(base)
    omega = rotoropt.analysis.hover_rotor_speeds(model)
    force, moment = _wrench(model, _state(u=7.0, v=-3.0, r=2.0), omega, wind=(4.0, 1.0, 0.0))
    # Without aero coefficients airspeed changes nothing: only thrust, no moment.
    np.testing.assert_allclose(force[:2], 0.0, atol=1e-15)
    np.testing.assert_allclose(force[2], -base.weight, rtol=1e-12)
    np.testing.assert_allclose(moment, 0.0, atol=1e-12)


def test_body_drag_sign_and_units(base):
    c = (0.1, 0.2, 0.3)  # N/(m/s)^2
    model = rotoropt.Model(base.replace(aero=Aero(drag=c)))
    omega = np.zeros(4)
    velocity = np.array([3.0, -1.0, 2.0])
    force, moment = _wrench(model, _state(*velocity), omega)
    expected = -np.linalg.norm(velocity) * np.array(c) * velocity  # N
    np.testing.assert_allclose(force, expected, rtol=ROUNDING)
    np.testing.assert_allclose(moment, 0.0, atol=1e-15)  # acts at the centre of mass


def test_wind_is_air_motion_in_ned(base):
    model = rotoropt.Model(base.replace(aero=Aero(drag=(0.1, 0.1, 0.1))))
    omega = np.zeros(4)
    # Still vehicle, air moving north at 4 m/s, nose east (psi = 90 deg): relative to the
    # air the vehicle moves south, which is its right (+b2), so the drag pushes left (-b2).
    force, _ = _wrench(model, _state(psi=math.pi / 2), omega, wind=(4.0, 0.0, 0.0))
    np.testing.assert_allclose(force, [0.0, -0.1 * 16.0, 0.0], rtol=ROUNDING, atol=1e-12)
    # Moving with the air is the same as still air: no drag.
    force, _ = _wrench(model, _state(v=-4.0, psi=math.pi / 2), omega, wind=(4.0, 0.0, 0.0))
    np.testing.assert_allclose(force, 0.0, atol=1e-12)


def test_rotor_drag_force_and_moment(base):
    k_h = 2e-4  # N s/m per rad/s
    vehicle = base.replace(
        aero=Aero(rotor_drag=k_h),
        rotors=tuple(dataclasses.replace(r, height=0.05) for r in base.rotors),
    )
    model = rotoropt.Model(vehicle)
    omega = np.full(4, 1000.0)
    u = 5.0
    force, moment = _wrench(model, _state(u=u), omega)
    thrust = 4 * vehicle.rotors[0].propeller.k_thrust * 1000.0**2
    # H = -Omega k_h v_x on every rotor; thrust unchanged (quadratic propellers).
    np.testing.assert_allclose(force, [-4 * 1000.0 * k_h * u, 0.0, -thrust], rtol=1e-12)
    # Drag above the centre of mass (hubs 5 cm up) pitches the nose up: M_y = +h sum H.
    assert moment[1] == pytest.approx(0.05 * 4 * 1000.0 * k_h * u, rel=1e-12)
    np.testing.assert_allclose(moment[[0, 2]], 0.0, atol=1e-12)


def test_rotor_drag_damps_yaw_rate(base):
    k_h = 2e-4
    model = rotoropt.Model(base.replace(aero=Aero(rotor_drag=k_h)))
    omega = np.full(4, 1000.0)
    r = 2.0  # rad/s
    _, moment = _wrench(model, _state(r=r), omega)
    # Each hub moves at r l tangentially; its H-force opposes that: M_z = -k_h sum Omega l^2 r.
    arms = np.array([rotor.arm for rotor in base.rotors])
    assert moment[2] == pytest.approx(-k_h * 1000.0 * np.sum(arms**2) * r, rel=1e-12)


def test_parameter_vector_carries_aero(base):
    model = rotoropt.Model(base)
    layout = model.parameters
    p = layout.values.copy()
    p[layout.index("drag_x")] = 0.1
    p[layout.index("rotor_drag")] = 2e-4
    x, omega, wind = _state(u=3.0), np.full(4, 900.0), np.array([1.0, 0.0, 0.0])
    with_p = np.asarray(model.dynamics_param(x, omega, wind, p)).ravel()
    direct = rotoropt.Model(base.replace(aero=Aero(drag=(0.1, 0.0, 0.0), rotor_drag=2e-4)))
    expected = np.asarray(direct.dynamics_wind(x, omega, wind)).ravel()
    np.testing.assert_allclose(with_p, expected, rtol=1e-12, atol=1e-12)


def test_vehicle_file_aero_table(tmp_path, base):
    text = (resources.files("rotoropt.vehicle") / "presets" / "racer-5in.toml").read_text()
    path = tmp_path / "racer_drag.toml"
    path.write_text(text + "\n[aero]\ndrag = [0.1, 0.2, 0.3]\nrotor_drag = 1e-4\n")
    vehicle = rotoropt.load_vehicle(path)
    assert vehicle.aero == Aero(drag=(0.1, 0.2, 0.3), rotor_drag=1e-4)
    assert base.aero == Aero()
    hummingbird = rotoropt.load_vehicle("hummingbird")
    assert hummingbird.aero == Aero(drag=(0.005, 0.005, 0.01), rotor_drag=1.19e-4)


_V, _C = ca.SX.sym("v", 3), ca.SX.sym("c", 3)
_DRAG = body_drag(_V, _C)
_DRAG_JACOBIAN = ca.Function(
    "drag", [_V, _C], [_DRAG, ca.jacobian(_DRAG, _V), ca.jacobian(ca.jacobian(_DRAG, _V), _V)]
)
COMPONENT = st.floats(-30.0, 30.0, allow_nan=False)  # m/s


def _analytic_jacobian(v, c):
    # d(-|v| c * v)/dv = -(|v| diag(c) + (c * v) v^T / |v|)
    speed = np.linalg.norm(v)
    return -(speed * np.diag(c) + np.outer(c * v, v) / speed)


@settings(max_examples=60, deadline=None)
@given(st.tuples(COMPONENT, COMPONENT, COMPONENT))
def test_body_drag_is_exact_away_from_zero(velocity):
    v = np.array(velocity)
    c = np.array([0.1, 0.2, 0.3])  # N/(m/s)^2
    force, jacobian, _ = (np.asarray(a) for a in _DRAG_JACOBIAN(v, c))
    speed = np.linalg.norm(v)
    # Absolute floor: ~50 ulp of the largest term, c |v|^2 (a component can be ~0).
    np.testing.assert_allclose(
        force.ravel(), -speed * c * v, rtol=ROUNDING, atol=ROUNDING * 0.3 * speed**2
    )
    if speed > 1e-3:  # the analytic form divides by |v|
        np.testing.assert_allclose(
            jacobian, _analytic_jacobian(v, c), rtol=0, atol=ROUNDING * (1 + speed)
        )


def test_body_drag_jacobian_matches_finite_differences():
    c = np.array([0.1, 0.2, 0.3])
    f = ca.Function("d", [_V, _C], [_DRAG])
    for v in (np.array([3.0, -1.0, 2.0]), np.array([1e-3, 0.0, 0.0]), np.array([0, 0, -15.0])):
        _, jacobian, _ = _DRAG_JACOBIAN(v, c)
        h = 1e-6 * max(1e-3, np.linalg.norm(v))
        # Central differences: truncation ~ h^2 |D^(3)|, rounding ~ 1e-16 |D| / h; 1e-7 of
        # the Jacobian's size is far above both at this step.
        columns = [
            (np.asarray(f(v + h * e, c)) - np.asarray(f(v - h * e, c))).ravel() / (2 * h)
            for e in np.eye(3)
        ]
        scale = np.abs(np.asarray(jacobian)).max()
        np.testing.assert_allclose(np.column_stack(columns), jacobian, rtol=0, atol=1e-7 * scale)


def test_body_drag_derivatives_at_rest_are_finite_and_zero():
    # sqrt(v . v) has derivative v / |v| = 0 / 0 at rest; the guard must not let a NaN through.
    force, jacobian, hessian = _DRAG_JACOBIAN(np.zeros(3), [0.1, 0.2, 0.3])
    assert np.all(np.isfinite(np.asarray(hessian)))
    np.testing.assert_array_equal(np.asarray(force), 0.0)
    # The exact Jacobian of c |v| v at 0 is 0 (|D| = c |v|^2 is of second order).
    np.testing.assert_array_equal(np.asarray(jacobian), 0.0)
    v = ca.SX.sym("v", 3)
    value, gradient = ca.Function("m", [v], [magnitude(v), ca.gradient(magnitude(v), v)])(
        [0.0, 0.0, 0.0]
    )
    assert float(value) == 0.0 and np.all(np.asarray(gradient) == 0.0)


def test_linearisation_at_hover_sees_no_body_drag():
    hummingbird = rotoropt.load_vehicle("hummingbird")  # preset body and rotor drag
    model = rotoropt.Model(hummingbird)
    hover = rotoropt.trim(model)
    system = rotoropt.linearize(model, hover)
    assert np.all(np.isfinite(system.A)) and np.all(np.isfinite(system.B))
    # Quadratic drag has zero slope at zero airspeed: the same A and B without body drag.
    rotor_drag_only = rotoropt.Model(
        hummingbird.replace(aero=Aero(rotor_drag=hummingbird.aero.rotor_drag))
    )
    reference = rotoropt.linearize(rotor_drag_only, hover)
    np.testing.assert_array_equal(system.A, reference.A)
    np.testing.assert_array_equal(system.B, reference.B)


def test_trimmed_pitch_balances_drag_exactly():
    # Isotropic body drag only, level flight at V: the drag is -c V^2 along the track, so the
    # thrust (along -b3) tilts by tan(theta) = -c V^2 / (m g) (nose down is theta < 0).
    # The former 1 mm/s smoothing of |v| moved this pitch by 1.4e-5 rad.
    c, speed = 0.1, 15.0
    vehicle = rotoropt.load_vehicle("tarot-t18").replace(aero=Aero(drag=(c, c, c)))
    result = rotoropt.trim(vehicle, forward=speed)
    expected = -math.atan(c * speed**2 / vehicle.weight)
    # The trim residual is < 1e-12 m/s^2, i.e. ~1e-13 of g in the tilt.
    assert result.pitch == pytest.approx(expected, abs=1e-12)
