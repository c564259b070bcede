"""A tune that converges: ipopt's own status, and the Ms bound checked by python-control."""

import warnings

import numpy as np
import pytest
from test_robustness import _broken_loops_python_control

from rotoropt.tuning import TuningOptions, tune_pid
from rotoropt.tuning._scenarios import Scenario

MS_MAX = 1.15


@pytest.fixture(scope="module")
def tuned():
    """Hummingbird, a 1 m step up of 0.5 s on the SX virtual machine, 40 frequencies a
    channel, a tight Ms bound that the defaults break (roll and pitch 1.525 at the input).
    ``acceptable_iter`` beyond ``max_iter``: only ipopt's full tolerance (1e-3) counts."""
    options = TuningOptions(
        scenarios=(Scenario("step up", target=(0.0, 0.0, -1.0)),),
        duration=0.5,
        compiled=False,
        ms_points=40,
        ms_max=MS_MAX,
        max_iter=60,
        acceptable_iter=1000,
    )
    return tune_pid("hummingbird", options)


def test_status_is_solve_succeeded(tuned):
    assert tuned.status == "Solve_Succeeded" and tuned.converged and tuned.success
    assert tuned.iterations < 60 and tuned.cost < tuned.initial_cost
    d = tuned.to_dict()
    assert d["converged"] is True and d["status"] == "Solve_Succeeded"
    assert d["iterations"] == tuned.iterations


def test_tuned_gains_meet_the_ms_bound_by_python_control(tuned):
    """The peak of |1 / (1 + l_i)| of every channel broken at the plant input, from
    python-control's state-space interconnection of the cascade (3rd-order Pade delays, 1500
    frequencies), is within the bound: the constraint held on 40 grid points is not a
    sampling artefact. 0.5 %: Pade against exact delays and the two grids
    (tests/test_robustness.py). The defaults break the bound by 33 %, and the tuned roll
    channel ends within 2 % of it (the bound is active: the check can fail)."""
    problem_channels, system = _channels_and_system(tuned)
    omega = np.logspace(-3, np.log10(np.pi * tuned.gains.inner_rate), 1500)
    peaks = {}
    for label, gains in (("initial", tuned.initial_gains), ("tuned", tuned.gains)):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # conditioning warnings of polynomial arithmetic
            broken = _broken_loops_python_control(problem_channels, system, gains.vector())
        peaks[label] = [
            float(np.max(np.abs(1 / (1 + np.squeeze(loop.frequency_response(omega).complex)))))
            for loop in broken
        ]
    assert max(peaks["initial"]) > 1.3 * MS_MAX
    assert max(peaks["tuned"]) <= MS_MAX * (1 + 5e-3)
    assert max(peaks["tuned"]) >= 0.98 * MS_MAX
    # The result's own margins (CasADi, dense grid) agree with python-control.
    ours = [m.ms for m in tuned.input_margins.values()]
    np.testing.assert_allclose(ours, peaks["tuned"], rtol=5e-3)


def _channels_and_system(result):
    """The hover linearisation and channels the tuner used (rebuilt from the result)."""
    from rotoropt.analysis._linearise import linearize
    from rotoropt.analysis._trim import trim
    from rotoropt.model._model import Model
    from rotoropt.pid._margins import hover_channels
    from rotoropt.tuning._problem import _motor_lag
    from rotoropt.vehicle._file import load_vehicle

    model = Model(load_vehicle("hummingbird"))
    system = linearize(model, trim(model), inputs="wrench")
    lag = _motor_lag(model, result.initial_gains.vector())
    return hover_channels(system, result.initial_gains, motor_lag=lag), system
