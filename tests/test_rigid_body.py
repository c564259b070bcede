"""Rigid body: torque-free motion (conservation, intermediate-axis instability) and the
translational equations, through the Model's own dynamics."""

import casadi as ca
import numpy as np
import pytest

import rotoropt
from rotoropt.physics import rigid_body_derivative

DURATION = 20.0  # s
SAMPLE = 0.1  # s between stored points of the cvodes run


def _rate_equations(model: rotoropt.Model) -> ca.Function:
    """omega -> omega_dot from Model.dynamics with the rotors stopped, level, at rest.

    With zero rotor speeds and zero velocity there is no force or moment, so the rate
    part is Euler's torque-free equations, ``I omega_dot = -omega x I omega``. Only the
    rates are integrated: the Euler angles would reach gimbal lock during a flip.
    """
    w = ca.SX.sym("omega", 3)
    x = ca.vertcat(ca.DM.zeros(9), w)
    xdot = model.dynamics(x, ca.DM.zeros(model.n_rotors))
    return ca.Function("rates", [w], [xdot[9:12]])


def _trajectory(model, w0) -> np.ndarray:
    step = rotoropt.model.cvodes_step(_rate_equations(model), SAMPLE)
    run = step.mapaccum("run", int(round(DURATION / SAMPLE)))
    return np.hstack([np.reshape(w0, (3, 1)), np.asarray(run(w0))]).T


@pytest.fixture(scope="module")
def asymmetric(models):
    model = models("asymmetric")
    moments = np.diag(model.vehicle.inertia_matrix)
    assert moments[0] < moments[1] < moments[2], "the test vehicle needs Ixx < Iyy < Izz"
    return model


def test_torque_free_motion_conserves_energy_and_angular_momentum(asymmetric):
    inertia = asymmetric.vehicle.inertia_matrix
    w0 = np.array([0.4, 2.0, 0.3])
    rates = _trajectory(asymmetric, w0)
    energy = 0.5 * np.einsum("ki,ij,kj->k", rates, inertia, rates)
    momentum = np.linalg.norm(rates @ inertia, axis=1)
    # cvodes runs at rtol = atol = 1e-12; 200 samples of accumulated error stay < 1e-9.
    assert np.max(np.abs(energy / energy[0] - 1)) < 1e-8
    assert np.max(np.abs(momentum / momentum[0] - 1)) < 1e-8
    # The motion is not trivial: the rates really do change.
    assert np.ptp(rates[:, 1]) > 1.0


@pytest.mark.parametrize(("axis", "stable"), [(0, True), (1, False), (2, True)])
def test_spin_about_principal_axes(asymmetric, axis, stable):
    w0 = np.full(3, 0.01)  # a small wobble, 0.5 % of the spin rate
    w0[axis] = 2.0
    spin = _trajectory(asymmetric, w0)[:, axis]
    if stable:
        # Spin about the smallest or largest moment: the wobble stays small (second order).
        assert spin.min() > 0.99 * w0[axis]
    else:
        # Intermediate axis: the wobble grows (rate ~0.8 /s here) and the spin flips.
        assert spin.min() < -0.9 * w0[axis]


def test_translational_equations_at_a_random_state():
    # v_dot = F/m + R_nb [0,0,g] - omega x v; r_dot = R_bn v; omega_dot = I^-1 (M - w x I w),
    # against numpy oracles typed from CONVENTIONS.md.
    rng = np.random.default_rng(1)
    state = rng.uniform(-1, 1, 12)
    force, moment = rng.uniform(-2, 2, 3), rng.uniform(-0.1, 0.1, 3)
    mass, gravity = 1.3, 9.81
    inertia = np.array([[0.02, 0.001, -0.002], [0.001, 0.03, 0.0005], [-0.002, 0.0005, 0.04]])
    xdot = np.asarray(
        rigid_body_derivative(state, force, moment, mass, ca.DM(inertia), gravity)
    ).ravel()
    phi, theta, psi = state[6:9]
    sf, cf, st, ct, sp, cp = (np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta),
                              np.sin(psi), np.cos(psi))  # fmt: skip
    r_nb = np.array(
        [
            [ct * cp, ct * sp, -st],
            [sf * st * cp - cf * sp, sf * st * sp + cf * cp, sf * ct],
            [cf * st * cp + sf * sp, cf * st * sp - sf * cp, cf * ct],
        ]
    )
    v, w = state[3:6], state[9:12]
    w_matrix = np.array([[1, sf * st / ct, cf * st / ct], [0, cf, -sf], [0, sf / ct, cf / ct]])
    expected = np.concatenate(
        [
            r_nb.T @ v,
            force / mass + r_nb @ [0, 0, gravity] - np.cross(w, v),
            w_matrix @ w,
            np.linalg.solve(inertia, moment - np.cross(w, inertia @ w)),
        ]
    )
    # Same arithmetic in a different order: rounding only.
    np.testing.assert_allclose(xdot, expected, rtol=1e-12, atol=1e-12)
