"""Loop sensitivities at hover: CasADi route against python-control, gradients, active Ms bound."""

import warnings

import casadi as ca
import numpy as np
import pytest

from rotoropt._gains import default_gains, gain_layout
from rotoropt._linearise import linearize
from rotoropt._model import Model
from rotoropt._robustness import hover_channels, loop_margins, sensitivity_function
from rotoropt._trim import trim
from rotoropt._tuning_nlp import minimise
from rotoropt._vehicle_file import load_vehicle


@pytest.fixture(scope="module")
def hover():
    model = Model(load_vehicle("hummingbird"))
    gains = default_gains(model)
    system = linearize(model, trim(model), inputs="wrench")
    return model, gains, system, hover_channels(system, gains, motor_lag=0.01)


def _margins(channels, system, vector):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # conditioning warnings of polynomial arithmetic
        return loop_margins(channels, system, vector)


def test_casadi_ms_matches_python_control(hover):
    _, gains, system, channels = hover
    f, labels, grids = sensitivity_function(channels, system, gains.vector().size, points=400)
    s = np.asarray(f(gains.vector())).ravel()
    margins = _margins(channels, system, gains.vector())
    k = 0
    for channel in channels:
        for loop in channel.loops:
            ms_casadi = s[k : k + 400].max()
            k += 400
            # Two grids (400 vs 4000 points) and a Pade delay against the exact one:
            # the peaks agree to a few tenths of a percent.
            assert ms_casadi == pytest.approx(margins[loop.name].ms, rel=5e-3)
            assert margins[loop.name].stable
            assert margins[loop.name].phase_margin > 30


def test_sensitivity_gradient_matches_central_differences(hover):
    _, gains, system, channels = hover
    f, _, _ = sensitivity_function(channels, system, gains.vector().size, points=50)
    g = ca.SX.sym("g", gains.vector().size)
    peak = ca.Function("peak", [g], [ca.sum1(f(g) ** 2)])
    grad = ca.Function("grad", [g], [ca.gradient(peak(g), g)])
    x = gains.vector()
    analytic = np.asarray(grad(x)).ravel()
    for name in ("rate_p_roll", "att_p_roll", "vel_i_x", "rate_d_tau"):
        i = gain_layout().index(name)
        h = 1e-6 * max(1.0, abs(x[i]))
        up, down = x.copy(), x.copy()
        up[i] += h
        down[i] -= h
        numeric = (float(peak(up)) - float(peak(down))) / (2 * h)
        # Central differences err by O(h^2) ~ 1e-12 relative; rounding ~1e-10/h dominates.
        assert analytic[i] == pytest.approx(numeric, rel=1e-5, abs=1e-8)


def test_tight_ms_bound_is_active_and_confirmed(hover):
    """Maximise the roll-rate gain under Ms <= 1.8 (1.64 at the defaults): the bound is hit."""
    _, gains, system, channels = hover
    roll = (channels[0].__class__(channels[0].actuator, channels[0].loops[:1], channels[0].lag),)
    f, _, _ = sensitivity_function(roll, system, gains.vector().size, points=300)
    i = gain_layout().index("rate_p_roll")
    base = gains.vector()
    theta = ca.MX.sym("theta")
    vector = ca.DM(base) + ca.DM(np.eye(base.size)[:, i] * base[i]) @ (theta - 1)
    cost = ca.Function("cost", [theta], [-theta])
    constraint = ca.Function("g", [theta], [f(vector)])
    solution = minimise(cost, [1.0], [0.1], [20.0], constraint=constraint, constraint_upper=1.8)
    assert solution.success, solution.message
    assert 1.0 < solution.x[0] < 20.0  # the Ms bound, not the gain bound, stops it
    tuned = base.copy()
    tuned[i] = base[i] * solution.x[0]
    margins = _margins(roll, system, tuned)
    # python-control's dense grid sees the peak between the 300 CasADi frequencies: at most
    # slightly higher than the bound.
    assert margins["roll rate"].ms == pytest.approx(1.8, rel=5e-3)
