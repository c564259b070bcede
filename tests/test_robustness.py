"""Loop sensitivities at hover: CasADi route against python-control, gradients, active Ms bound."""

import math
import warnings

import casadi as ca
import control
import numpy as np
import pytest

from rotoropt.analysis._linearise import linearize
from rotoropt.analysis._trim import trim
from rotoropt.model._model import Model
from rotoropt.pid._gains import default_gains, gain_layout
from rotoropt.pid._margins import (
    Channel,
    Loop,
    _controller_tf,
    hover_channels,
    loop_margins,
    sensitivity_function,
)
from rotoropt.pid._margins_input import input_margins
from rotoropt.tuning._nlp import minimise
from rotoropt.vehicle._file import load_vehicle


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


# ------------------------------------------- margins of the closed cascade at the plant input
def _integrator_plant(angle):
    """Four integrators ``y = R u / s``; ``R`` turns the first two inputs by ``angle``."""
    c, s = math.cos(angle), math.sin(angle)
    mix = np.eye(4)
    mix[:2, :2] = [[c, -s], [s, c]]
    system = control.ss(
        np.zeros((4, 4)),
        mix,
        np.eye(4),
        np.zeros((4, 4)),
        inputs=["T", "M_x", "M_y", "M_z"],
        states=["a", "b", "c", "d"],
        outputs=["a", "b", "c", "d"],
    )
    channels = tuple(
        Channel(actuator, (Loop(name, name, 1e-9, kp=0),))  # 1 ns hold: no delay to speak of
        for actuator, name in zip(("T", "M_x", "M_y", "M_z"), "abcd", strict=True)
    )
    return system, channels


def test_input_margins_of_decoupled_integrators_are_textbook():
    """``L = k I / s``: ``S = s / (s + k)``, so Ms = 1 (approached at high frequency), phase
    margin 90 deg, and ``|S - 1/2| = 1/2`` at every frequency: disk
    margin 2 in every channel and for all four at once."""
    system, channels = _integrator_plant(0.0)
    margins, alpha = input_margins(channels, system, [3.0])
    for m in margins.values():
        assert m.ms == pytest.approx(1.0, abs=1e-6)
        assert m.phase_margin == pytest.approx(90.0, abs=1e-3)  # 1 ns delay: 1e-7 deg at 3 rad/s
        assert m.crossover == pytest.approx(3.0, rel=1e-4)  # linear interpolation, 160/decade
        # The hold's delay exp(-s T/2), T = 1 ns, turns the phase to -180 deg at the grid's
        # end, w = pi / T: gain margin pi / (k T).
        assert m.gain_margin == pytest.approx(math.pi / (3.0 * 1e-9), rel=1e-3)
        assert m.gain_margin_lower == 0.0
        assert m.disk_margin == pytest.approx(2.0, rel=1e-6)
    assert alpha == pytest.approx(2.0, rel=1e-6)


def test_input_margins_of_coupled_integrators_by_hand():
    """``L = k R / s`` with ``R`` a rotation by theta = 30 deg in the first two channels.

    Loop 1 broken, loop 2 closed: ``l_1 = L11 - L12 L21 / (1 + L22) = (k c s + k^2) /
    (s (s + k c))``, ``|l_1(j w)| = 1`` at ``w = k`` exactly, phase margin ``90 + atan(c) -
    atan(1/c)`` = 81.79 deg. The loops one at a time look fine, the simultaneous ones less
    so: ``S - I/2`` is normal with eigenvalues ``(s - k e^{-+j theta}) / (2 (s + k
    e^{-+j theta}))``, peak ``sqrt((1 + sin) / (1 - sin)) / 2`` at ``w = k``, so the MIMO disk
    margin is ``2 sqrt((1 - sin theta) / (1 + sin theta))`` = 2/sqrt(3) (mu equals the
    largest singular value for a normal matrix)."""
    theta, k = math.radians(30.0), 2.0
    c = math.cos(theta)
    system, channels = _integrator_plant(theta)
    margins, alpha = input_margins(channels, system, [k])
    roll = margins["roll"]
    assert roll.crossover == pytest.approx(k, rel=1e-4)
    assert roll.phase_margin == pytest.approx(
        90 + math.degrees(math.atan(c) - math.atan(1 / c)), abs=1e-3
    )
    w = np.logspace(-3, 3, 200001)
    s = 1j * w
    s11 = s * (s + k * c) / (s * s + 2 * k * c * s + k * k)  # 1 / (1 + l_1)
    assert roll.ms == pytest.approx(np.max(np.abs(s11)), rel=1e-5)
    assert roll.disk_margin == pytest.approx(1 / np.max(np.abs(s11 - 0.5)), rel=1e-5)
    assert margins["pitch"].disk_margin == pytest.approx(2.0, rel=1e-6)  # uncoupled channel
    expected = 2 * math.sqrt((1 - math.sin(theta)) / (1 + math.sin(theta)))
    # The D-scaled bound is exact here; the grid (160 points a decade) sits within 1e-5 of w = k.
    assert alpha == pytest.approx(expected, rel=1e-4)
    assert alpha < min(m.disk_margin for m in margins.values())


def _broken_loops_python_control(channels, system, gains):
    """The same cascade with python-control: controller and plant as state-space systems
    (Pade delays), ``L = K P``, and loop i broken with the other three closed by
    ``control.feedback(L, diag(1, .., 0 at i, .., 1))``: the i-th diagonal entry is then the
    broken loop ``l_i`` (Skogestad & Postlethwaite)."""
    order = ("T", "M_x", "M_y", "M_z")
    by_actuator = {ch.actuator: ch for ch in channels}
    n = system.A.shape[0]
    rows = []
    for actuator in order:
        row = None  # Horner form, outer loop first: u = fb_1 y_1 + ref_1 (fb_2 y_2 + ...)
        for loop in reversed(by_actuator[actuator].loops):
            feedback, reference = _controller_tf(loop, gains)
            pick = np.zeros((1, n))
            pick[0, system.output_labels.index(loop.output)] = 1.0
            term = control.ss(feedback) * control.ss([], [], [], pick)
            row = term if row is None else term + control.ss(reference) * row
        rows.append(row)
    big_k = control.append(*rows) * control.ss([], [], [], np.vstack([np.eye(n)] * 4))
    lag = by_actuator["T"].lag
    columns = [system.input_labels.index(a) for a in order]
    plant = control.ss(system.A, system.B[:, columns], system.C, 0) * control.append(
        *[control.ss(control.tf([1], [lag, 1]))] * 4
    )
    big_l = big_k * plant
    broken = []
    for i in range(4):
        others = np.eye(4)
        others[i, i] = 0.0
        broken.append(control.feedback(big_l, control.ss([], [], [], others))[i, i])
    return broken


@pytest.mark.parametrize("name", ["hummingbird", "fly_products_inertia"])
def test_input_margins_match_python_control_on_the_broken_loops(models, name):
    """CasADi route (exact delays, complex 4 x 4 inverse) against python-control's
    interconnection of the same loops (3rd-order Pade delays, state-space algebra) and its
    margins of each broken loop. Pade against exact delays and two grids: a few tenths of a
    percent in Ms and the margins (as for the per-loop figures above)."""
    model = models(name)
    gains = default_gains(model)
    system = linearize(model, trim(model), inputs="wrench")
    channels = hover_channels(system, gains, motor_lag=0.01)
    margins, _ = input_margins(channels, system, gains.vector())
    omega = np.logspace(-3, math.log10(math.pi * gains.inner_rate), 1500)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        broken = _broken_loops_python_control(channels, system, gains.vector())
        for m, loop in zip(margins.values(), broken, strict=True):
            response = np.squeeze(loop.frequency_response(omega).complex)
            assert m.ms == pytest.approx(np.max(np.abs(1 / (1 + response))), rel=5e-3)
            gm, pm, _, _, wc, _ = control.stability_margins(control.frd(response, omega))
            assert m.phase_margin == pytest.approx(pm, rel=5e-3)
            assert m.crossover == pytest.approx(wc, rel=5e-3)
            # python-control gives the -180 deg crossing closest to 1 in log: up or down.
            nearest = (
                m.gain_margin if m.gain_margin * m.gain_margin_lower < 1 else m.gain_margin_lower
            )
            assert gm == pytest.approx(nearest, rel=2e-2)
            dm, _, _ = control.disk_margins(loop, omega)
            assert m.disk_margin == pytest.approx(dm, rel=5e-3)
