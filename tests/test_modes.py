"""Modes and controllability of linear models: analytic cases and the vehicles' own."""

import math

import control
import numpy as np
import pytest
from conftest import without_diameter

import rotoropt
from rotoropt import linearize, modes, trim
from rotoropt.analysis import controllability, motor_time_constants


def _ss(a, b, names=None):
    n = np.asarray(a).shape[0]
    names = names or [f"s{k}" for k in range(n)]
    return control.ss(a, b, np.eye(n), 0, states=names, outputs=names)


def test_second_order_mode_numbers():
    wn, zeta = 3.0, 0.2
    system = _ss([[0, 1], [-(wn**2), -2 * zeta * wn]], [[0], [1]], ["pos", "vel"])
    (mode,) = modes(system)
    assert mode.natural_frequency == pytest.approx(wn, rel=1e-12)
    assert mode.damping == pytest.approx(zeta, rel=1e-12)
    assert mode.time_constant == pytest.approx(1 / (zeta * wn), rel=1e-12)
    assert mode.oscillatory and mode.stable
    assert {name for name, _ in mode.participation} == {"pos", "vel"}


def test_real_modes_integrators_and_unstable():
    system = _ss(np.diag([0.0, -2.0, 0.5]), np.eye(3), ["a", "b", "c"])
    found = {m.dominant: m for m in modes(system)}
    assert found["a"].eigenvalue == 0 and math.isinf(found["a"].time_constant)
    assert found["a"].damping == 0.0
    assert found["b"].time_constant == pytest.approx(0.5)
    assert found["b"].damping == pytest.approx(1.0)
    assert not found["c"].stable and found["c"].time_constant == pytest.approx(-2.0)
    assert found["c"].damping == pytest.approx(-1.0)


def test_discrete_modes_map_back_to_continuous():
    continuous = _ss([[0, 1], [-4.0, -0.8]], [[0], [1]])
    discrete = control.c2d(continuous, 0.05)
    (c_mode,) = modes(continuous)
    (d_mode,) = modes(discrete)
    # log(exp(s dt)) / dt recovers s exactly up to rounding (|s dt| < pi).
    assert d_mode.eigenvalue == pytest.approx(c_mode.eigenvalue, rel=1e-10)


@pytest.fixture(scope="module")
def hummingbird():
    # Without a diameter: the rotor torque is k_torque Omega^2, so the motor modes decouple
    # exactly and the attitude stays a double integrator. With momentum theory a climb or a
    # body rate changes the rotor load, which damps heave and attitude through the motors
    # (tests/test_inflow.py).
    return rotoropt.Model(without_diameter(rotoropt.load_vehicle("hummingbird")))


def test_vehicle_modes_motor_and_drag(hummingbird):
    point = trim(hummingbird)
    system = linearize(hummingbird, point, inputs="voltage")
    taus = motor_time_constants(system)
    # The preset's rotor inertia was chosen for a 12.5 ms time constant at hover (RotorS).
    np.testing.assert_allclose(taus, 0.0125, rtol=0.01)
    found = modes(system)
    motor_modes = [m for m in found if m.dominant.startswith("Omega_")]
    assert len(motor_modes) == 4
    np.testing.assert_allclose([m.time_constant for m in motor_modes], taus, rtol=1e-9)
    # Rotor drag damps horizontal velocity: u_dot = -(k_h sum Omega / m) u at hover.
    k_h = hummingbird.vehicle.aero.rotor_drag
    rate = k_h * point.rotor_speed.sum() / hummingbird.vehicle.mass
    drag_modes = [m for m in found if ("u" in dict(m.participation)) and m.eigenvalue != 0]
    assert drag_modes and drag_modes[0].eigenvalue.real == pytest.approx(-rate, rel=1e-9)
    # Nine integrators: position, attitude double integrators (no aerodynamic moment),
    # reported as one mode whose subspace moves position, yaw, attitude and their rates.
    (zero,) = [m for m in found if m.eigenvalue == 0]
    assert zero.multiplicity == 9
    assert {"x", "y", "z", "phi", "theta", "psi"} <= set(dict(zero.participation))


def test_motor_time_constants_need_motor_states(hummingbird):
    point = trim(hummingbird)
    with pytest.raises(ValueError, match="inputs='voltage'"):
        motor_time_constants(linearize(hummingbird, point))
    with pytest.raises(ValueError, match="continuous"):
        motor_time_constants(linearize(hummingbird, point, inputs="voltage", discrete_dt=0.01))


@pytest.mark.parametrize("inputs", ["rotor_speed", "voltage", "wrench"])
@pytest.mark.parametrize("name", rotoropt.preset_names())
def test_vehicles_are_controllable_at_hover(name, inputs):
    model = rotoropt.Model(rotoropt.load_vehicle(name))
    result = controllability(linearize(model, trim(model), inputs=inputs))
    assert result.controllable and result.rank == result.n_states
    assert 0 < result.margin <= 1


def test_uncontrollable_direction_is_found():
    # Two decoupled integrators, only the first actuated.
    system = _ss(np.zeros((2, 2)), [[1.0], [0.0]], ["driven", "free"])
    result = controllability(system)
    assert result.rank == 1 and not result.controllable
    assert result.margin == 0.0
    assert result.weakest[0][0] == "free"


def test_margin_ignores_input_and_state_row_units():
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(4, 4)), rng.normal(size=(4, 2))
    base = controllability(_ss(a, b)).margin
    # Input units (a positive column scaling of B) change nothing: B's columns are normalised.
    assert controllability(_ss(a, b @ np.diag([1e-4, 30.0]))).margin == pytest.approx(
        base, rel=1e-12
    )


def test_weakly_coupled_state_has_small_margin():
    # The second state is reached only through a coupling of size eps.
    margins = [
        controllability(_ss([[-1.0, 0.0], [eps, -2.0]], [[1.0], [0.0]])).margin
        for eps in (1.0, 1e-3)
    ]
    assert margins[1] < margins[0]


def test_repeated_zero_eigenvalue_is_one_mode_over_its_subspace():
    """A double integrator (a Jordan block: eig returns two parallel eigenvectors, both
    "pos") beside a lag: one zero mode of multiplicity 2 whose subspace moves pos and vel
    equally, and the lag's mode alone."""
    system = _ss([[0, 1, 0], [0, 0, 0], [0, 0, -2.0]], [[0], [1], [1]], ["pos", "vel", "lag"])
    zero, lag = modes(system)
    assert zero.eigenvalue == 0 and zero.multiplicity == 2
    assert dict(zero.participation) == pytest.approx({"pos": 1.0, "vel": 1.0}, abs=1e-12)
    assert lag.multiplicity == 1 and lag.dominant == "lag"
    assert lag.eigenvalue.real == pytest.approx(-2.0, rel=1e-12)
