"""The RTI's stage Function against the plain route: forward-mode Jacobians and ``J' J``."""

from functools import partial

import casadi as ca
import numpy as np
import pytest

from rotoropt.mpc._nmpc_model import soft_quantities, state_error
from rotoropt.mpc._nonlinear import NonlinearMpc
from rotoropt.mpc._shooting_stage import reverse_jacobian, stage_function


@pytest.fixture(scope="module")
def lagged(models):
    return NonlinearMpc(models("crazyflie"), compiled=False, riccati=False)


def _point(rng, n_x, n):
    x = np.zeros(n_x)
    x[3:6] = rng.uniform(-1, 1, 3)
    x[6:9] = rng.uniform(-0.3, 0.3, 3)
    x[9:12] = rng.uniform(-1, 1, 3)
    x[12:] = rng.uniform(-0.2, 0.2, n_x - 12)
    return x, rng.uniform(-0.2, 0.2, n), rng.uniform(-0.5, 0.5, 6)


def test_reverse_jacobian_is_the_jacobian(lagged):
    """Reverse-mode sweeps give CasADi's default (forward) Jacobian of the lagged-rotor step
    to rounding (1e-12 of the largest entry: the two orders of the same products), at a
    point away from hover."""
    step, n_x, n = lagged.step, lagged.n_states, lagged.n_rotors
    x, s, d = ca.SX.sym("x", n_x), ca.SX.sym("s", n), ca.SX.sym("d", 6)
    z = ca.vertcat(x, s)
    out = step(x, s, d)
    both = ca.Function("j", [z, d], [reverse_jacobian(out, z), ca.jacobian(out, z)])
    xv, sv, dv = _point(np.random.default_rng(3), n_x, n)
    rev, fwd = (np.asarray(v) for v in both(np.concatenate([xv, sv]), dv))
    assert np.max(np.abs(fwd)) > 0.5
    np.testing.assert_allclose(rev, fwd, rtol=0, atol=1e-12 * np.max(np.abs(fwd)))


def test_stage_hessian_is_j_transpose_j(lagged):
    """``E' M E`` (upper triangle) and ``E' M e`` with ``M = W' W`` equal the Gauss-Newton
    ``J' J`` and ``J' r`` of the residual ``r = W e`` (``J = W E``) to rounding, for the
    terminal weight (dense ``W``) at a point away from the reference."""
    cfg, n_x, n = lagged.config, lagged.n_states, lagged.n_rotors
    stage = stage_function(
        lagged.step,
        state_error,
        partial(soft_quantities, faces=cfg.tilt_faces()),
        cfg.soft_limits(),
        n_x,
    )
    rng = np.random.default_rng(4)
    xk, sk, d = _point(rng, n_x, n)
    xn, _, _ = _point(rng, n_x, n)
    ref = rng.uniform(-0.3, 0.3, n_x)
    w_sqrt = lagged._weights()[1]
    out = stage(xk, sk, xn, ref, d, w_sqrt.T @ w_sqrt)
    hx, gx = np.asarray(ca.densify(out[3])), np.asarray(out[4]).ravel()
    x_sym = ca.SX.sym("x", n_x)
    residual = ca.DM(w_sqrt) @ state_error(x_sym, ca.DM(ref))
    jac = ca.Function("r", [x_sym], [ca.jacobian(residual, x_sym), residual])
    j, r = (np.asarray(v) for v in jac(xn))
    scale = np.max(np.abs(j.T @ j))
    np.testing.assert_allclose(hx, np.triu(j.T @ j), rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(gx, (j.T @ r).ravel(), rtol=0, atol=1e-12 * scale)
    assert np.max(np.abs(gx)) > 1e-3
