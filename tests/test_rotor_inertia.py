"""Rotor inertia (CONVENTIONS.md, "Rotor inertia"): gyroscopic moment, spin-up reaction,
angular momentum conservation, and the flag that turns it off."""

import casadi as ca
import numpy as np
import pytest

import rotoropt
from rotoropt._util.codegen import generate_code
from rotoropt.physics._frames import rotation_body_from_inertial

PRESETS = rotoropt.preset_names()


def _both(name):
    vehicle = rotoropt.load_vehicle(name)
    return rotoropt.Model(vehicle), rotoropt.Model(vehicle, rotor_inertia=False)


def _rotor_inertia(model) -> np.ndarray:
    return np.array([rotor.motor.rotor_inertia for rotor in model.vehicle.rotors])


@pytest.mark.parametrize("name", ["hummingbird", "hexacopter"])
def test_gyroscopic_moment_matches_a_hand_calculation(name):
    """Rolling at p with net rotor momentum h_z along +b3: -omega x h = (0, p h_z, 0)."""
    on, off = _both(name)
    spin = np.array(on.spin)
    hover = rotoropt.analysis.hover_rotor_speeds(on)
    speeds = hover * (1 + 0.1 * spin)  # clockwise rotors faster: h_z > 0 (along +b3, down)
    h_z = float(np.sum(spin * _rotor_inertia(on) * speeds))
    assert h_z > 0
    x = np.zeros(12)
    x[9] = 1.5  # p, rad/s
    difference = np.asarray(on.dynamics(x, speeds) - off.dynamics(x, speeds)).ravel()
    expected = np.linalg.solve(on.vehicle.inertia_matrix, [0.0, x[9] * h_z, 0.0])
    # Both sides are a few floating-point operations on numbers of order 1: 1e-12 relative.
    np.testing.assert_allclose(difference[9:12], expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(difference[:9], 0.0)
    # Rolling right with net clockwise rotor momentum pitches the nose up (q_dot > 0).
    assert difference[10] > 0


@pytest.mark.parametrize("name", PRESETS)
def test_voltage_step_reacts_on_the_airframe_at_once(name):
    """Just after a voltage step the speeds (hence the propeller loads) have not moved, so
    the whole yaw acceleration is the motors' torque change reacting on the airframe:
    Izz r_dot = -sum_i spin_i k_tau dv_i / R_i, whatever the rotor inertia; none without it."""
    on, off = _both(name)
    trim = rotoropt.trim(on)
    spin = np.array(on.spin)
    dv = 0.05 * trim.voltage * spin
    x = np.concatenate([trim.state, trim.rotor_speed])
    motors = [r.motor for r in on.vehicle.rotors]
    torque_change = -np.sum([s * m.torque_constant * d / m.resistance
                             for s, m, d in zip(spin, motors, dv, strict=True)])  # fmt: skip
    expected = np.linalg.solve(on.vehicle.inertia_matrix, [0.0, 0.0, torque_change])
    xdot_on = np.asarray(on.dynamics_motors(x, trim.voltage + dv), dtype=float).ravel()
    xdot_off = np.asarray(off.dynamics_motors(x, trim.voltage + dv), dtype=float).ravel()
    # The trim's own residual (< 1e-9 rad/s^2) sits on top; 1e-8 relative covers it.
    np.testing.assert_allclose(xdot_on[9:12], expected, rtol=1e-8, atol=1e-8 * abs(expected[2]))
    np.testing.assert_allclose(xdot_off[9:12], 0.0, atol=1e-8 * abs(expected[2]))
    # The motor rows are the same equation in both models.
    np.testing.assert_array_equal(xdot_on[12:], xdot_off[12:])


def _momentum_drift(model, dt: float, duration: float = 0.5) -> float:
    """Largest relative change of the inertial angular momentum over a motor-driven tumble
    with every external moment removed (no propeller loads, no drag; gravity acts at the
    centre of mass): L_n = R_bn (I omega + sum_i spin_i J_i Omega_i b3)."""
    layout, n = model.parameters, model.n_rotors
    p = layout.values.copy()
    for i in range(n):
        p[layout.index(f"k_thrust[{i}]")] = p[layout.index(f"k_torque[{i}]")] = 0.0
    for key in ("drag_x", "drag_y", "drag_z", "rotor_drag"):
        p[layout.index(key)] = 0.0
    x, v = ca.SX.sym("x", 12 + n), ca.SX.sym("v", n)
    f = ca.Function("free", [x, v], [model.dynamics_motors_param(x, v, ca.DM.zeros(3), p)])
    steps = round(duration / dt)
    run = rotoropt.model.explicit_rk_step(f, dt).mapaccum(steps)
    # Tumbling, with the motors spinning rotors up and down at unequal voltages.
    x0 = np.concatenate(
        [
            np.zeros(6),
            [0.2, -0.1, 0.3],
            [1.0, -0.5, 2.0],
            rotoropt.analysis.hover_rotor_speeds(model),
        ]
    )
    volts = model.v_max * np.linspace(0.2, 0.9, n)
    states = np.vstack([x0, np.asarray(run(x0, volts)).T])
    spin_inertia = np.array(model.spin) * _rotor_inertia(model)
    momenta = []
    for state in states:
        r_nb = np.asarray(rotation_body_from_inertial(*state[6:9]), dtype=float)
        body = model.vehicle.inertia_matrix @ state[9:12]
        body[2] += spin_inertia @ state[12:]
        momenta.append(r_nb.T @ body)
    momenta = np.array(momenta)
    return float(np.max(np.linalg.norm(momenta - momenta[0], axis=1)) / np.linalg.norm(momenta[0]))


@pytest.mark.parametrize("name", ["crazyflie", "hummingbird"])
def test_total_angular_momentum_is_conserved(name):
    """With no external moment, body plus rotor angular momentum in inertial axes is
    constant; what RK4 leaves is its own error, which falls as dt^4 (16x per halving)."""
    on, off = _both(name)
    coarse, fine = _momentum_drift(on, 1e-3), _momentum_drift(on, 5e-4)
    # Measured ratios 16.0 (crazyflie) and 16.2 (hummingbird): RK4's order, 8..32 allows
    # one order of slack either side of 16 without admitting a non-convergent drift.
    assert 8 < coarse / fine < 32
    assert fine < 1e-8  # measured 9e-9 (crazyflie, its large effective J) and 2e-13
    # Without rotor inertia the same tumble does not conserve it (measured 0.2 and 19).
    assert _momentum_drift(off, 5e-4) > 1e-2


@pytest.mark.parametrize("name", PRESETS)
def test_yaw_response_50ms_after_a_voltage_step(name):
    """The spin-up reaction multiplies the open-loop yaw rate 50 ms after a differential
    voltage step (2 % of the hover voltage) by 1.9 (tarot-t18) to 8 (crazyflie, whose J is
    an effective inertia about 10x the physical one); docs/model.md lists the figures."""
    ratios = {}
    for model in _both(name):
        trim = rotoropt.trim(model)
        volts = trim.voltage * (1 - 0.02 * np.array(model.spin))
        run = rotoropt.model.explicit_rk_step(model.dynamics_motors, 1e-4).mapaccum(500)
        final = np.asarray(run(np.concatenate([trim.state, trim.rotor_speed]), volts))[:, -1]
        ratios[model.rotor_inertia] = float(final[11])
    assert ratios[False] > 0  # slower clockwise rotors yaw the airframe clockwise
    # Measured 1.86 (tarot-t18) .. 8.05 (crazyflie): 1.5 and 10 bracket them all.
    assert 1.5 < ratios[True] / ratios[False] < 10


def test_dynamics_accel_is_the_body_rows_of_dynamics_motors():
    """One body equation: dynamics_motors' body rows are dynamics_accel at the motors'
    own rotor acceleration, and dynamics is dynamics_accel at zero acceleration."""
    model = rotoropt.Model(rotoropt.load_vehicle("hexacopter"))
    rng = np.random.default_rng(3)
    n = model.n_rotors
    x = np.concatenate([rng.uniform(-1, 1, 12), rotoropt.analysis.hover_rotor_speeds(model)])
    volts = model.v_max * rng.uniform(0.3, 0.8, n)
    full = np.asarray(model.dynamics_motors(x, volts), dtype=float).ravel()
    accel = np.asarray(model.dynamics_accel(x[:12], x[12:], full[12:]), dtype=float).ravel()
    # Same operations in a different CasADi graph: rounding only.
    np.testing.assert_allclose(accel, full[:12], rtol=1e-13, atol=1e-12)
    np.testing.assert_array_equal(
        np.asarray(model.dynamics_accel(x[:12], x[12:], np.zeros(n))),
        np.asarray(model.dynamics(x[:12], x[12:])),
    )


def test_models_with_and_without_rotor_inertia_never_share_compiled_code():
    """The code cache keys on the generated C: the two models' Functions differ."""
    on, off = _both("hummingbird")
    for name in ("dynamics", "dynamics_motors", "dynamics_motors_param"):
        assert generate_code(getattr(on, name)) != generate_code(getattr(off, name))


def test_rotor_inertia_must_be_a_bool():
    with pytest.raises(TypeError, match="rotor_inertia = 1"):
        rotoropt.Model(rotoropt.load_vehicle("hummingbird"), rotor_inertia=1)


@pytest.mark.parametrize("inertia", [True, False])
def test_mpc_hover_model_feels_the_spin_up_reaction(inertia):
    """The MPCs' lagged rotors accelerate at dOmega/dt = (Omega_h / 2)(s_c - s) / tau_cl; the
    reaction -spin J dOmega/dt / Izz puts the commands straight into the yaw-rate row:
    B[r, i] = -spin_i J_i Omega_h,i / (2 tau_cl,i Izz), and nothing without rotor inertia."""
    from rotoropt.mpc._config import HoverModel

    model = rotoropt.Model(rotoropt.load_vehicle("hummingbird"), rotor_inertia=inertia)
    hover = HoverModel(model, 0.02, lag=True)
    _, b = hover.continuous
    spin, j = np.array(model.spin), _rotor_inertia(model)
    izz = model.vehicle.inertia_matrix[2, 2]  # diagonal inertia: no cross-coupling rows
    expected = -spin * j * hover.omega_hover / (2 * hover.lag.time_constant * izz)
    # A Jacobian evaluation against the same products typed here: rounding only.
    np.testing.assert_allclose(b[11], expected if inertia else 0.0, rtol=1e-12, atol=0)
    np.testing.assert_array_equal(b[:11], 0.0)
