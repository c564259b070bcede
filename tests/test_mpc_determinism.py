"""A simulated MPC flight is a function of its inputs: no wall clock, thread count or
machine load changes it (issue #11, point 1), and the real-time cap is opt-in."""

import hashlib
import logging
import os
import subprocess
import sys
import warnings

import numpy as np
import osqp
import pytest
import scipy.sparse as sp

import rotoropt
from rotoropt.mpc import LinearMpc, MpcConfig, NonlinearMpc
from rotoropt.mpc._osqp_call import solver_output_to_log
from rotoropt.references._curves import circle, step

# A short flight of each MPC on the Crazyflie circle, hashed bit for bit. It runs here
# and in a child process whose BLAS has one thread; both print the same lines.
_FLIGHTS = """
import hashlib, sys
import numpy as np
import rotoropt
from rotoropt.mpc import LinearMpc
from rotoropt.mpc import NonlinearMpc
model = rotoropt.Model(rotoropt.load_vehicle("crazyflie"))
reference = rotoropt.references.circle(1.0, 5.0)
for kind in (LinearMpc, NonlinearMpc):
    mpc = kind(model, reference=reference)
    flight = rotoropt.fly(model, reference, controller=mpc, duration=1.0)
    digest = hashlib.sha256(np.ascontiguousarray(flight.state).tobytes()).hexdigest()
    print(kind.__name__, digest, mpc.statistics().time_limited)
"""


def _hogs(count: int) -> list[subprocess.Popen]:
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(count)]


def _digest(flight) -> str:
    return hashlib.sha256(np.ascontiguousarray(flight.state).tobytes()).hexdigest()


def test_flights_identical_under_load_and_with_one_blas_thread():
    """The same flights, once with two CPU hogs on this (2-core) machine and the default
    BLAS threads, once in a quiet child process with one BLAS thread: bit-identical.
    Under the old 2 ms wall-clock cap the loaded NMPC lost half its ADMM iterations."""
    hogs = _hogs(2)
    try:
        loaded = subprocess.run(
            [sys.executable, "-c", _FLIGHTS], capture_output=True, text=True, check=True
        ).stdout
    finally:
        for hog in hogs:
            hog.kill()
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    quiet = subprocess.run(
        [sys.executable, "-c", _FLIGHTS], capture_output=True, text=True, check=True, env=env
    ).stdout
    assert loaded == quiet
    lines = loaded.split("\n")
    assert lines[0].startswith("LinearMpc") and lines[1].startswith("NonlinearMpc")
    assert all(line.endswith(" 0") for line in lines[:2])  # nothing time-limited


@pytest.mark.parametrize("kind", [LinearMpc, NonlinearMpc])
def test_a_reused_controller_flies_the_same_flight(models, kind):
    """reset() forgets what a flight adapted (OSQP's rho, warm starts): a second flight
    with the same controller object is bit-identical to the first."""
    model = models("crazyflie")
    reference = circle(1.0, 5.0)
    mpc = kind(model, reference=reference)
    first = rotoropt.fly(model, reference, controller=mpc, duration=0.6)
    second = rotoropt.fly(model, reference, controller=mpc, duration=0.6)
    assert _digest(first) == _digest(second)


def test_no_wall_clock_cap_by_default():
    config = MpcConfig()
    assert config.real_time is None
    # OSQP needs a positive limit: the default is one no solve can reach (30 years).
    assert config.osqp_settings()["time_limit"] >= 1e9
    assert MpcConfig(real_time=2e-3).osqp_settings()["time_limit"] == 2e-3
    with pytest.raises(ValueError, match="real_time = -1"):
        MpcConfig(real_time=-1.0)


def test_time_limit_is_a_deprecated_alias():
    with pytest.warns(DeprecationWarning, match="real_time"):
        config = MpcConfig(time_limit=3e-3)
    assert config.real_time == 3e-3
    with pytest.warns(DeprecationWarning):
        assert MpcConfig(time_limit=0.0).real_time is None
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        MpcConfig()  # no warning without the old name


@pytest.mark.parametrize("kind", [LinearMpc, NonlinearMpc])
def test_real_time_mode_counts_the_capped_steps(models, kind):
    """A cap no solve can meet (0.1 us) stops every QP: each step is counted as
    time-limited, apart from the iteration-limited ones, and the flight still flies
    (the capped iterates are applied, the NMPC's guarded)."""
    model = models("crazyflie")
    # A 1 m step, where every QP has work to do: on the circle, with rotor inertia in the
    # model, the LMPC's warm start already meets OSQP's tolerance at iteration 0 on 17 of
    # the 20 steps (status "solved", rightly not counted as capped).
    reference = step((1.0, 0.0, 0.0))
    mpc = kind(model, reference=reference, config=MpcConfig(real_time=1e-7))
    flight = rotoropt.fly(model, reference, controller=mpc, duration=0.4)
    stats = mpc.statistics()
    assert stats.time_limited == stats.steps == 20
    assert stats.iteration_limited == 0
    assert flight.controller_info["time_limited"] == 20
    assert np.all(np.isfinite(flight.state))


def test_solver_messages_go_to_the_log_not_stdout(capsys, caplog):
    """OSQP's error text for a matrix update it rejects reaches the logger only."""
    solver = osqp.OSQP()
    eye = sp.csc_matrix(np.eye(2))
    solver.setup(eye, np.zeros(2), eye, -np.ones(2), np.ones(2), verbose=False)
    with caplog.at_level(logging.DEBUG, logger="rotoropt.mpc"), solver_output_to_log():
        code = solver._solver.update_data_mat(
            P_x=np.array([-1.0, np.nan]), P_i=None, A_x=np.ones(2), A_i=None
        )
    assert code != 0
    assert capsys.readouterr().out == ""
    assert any("quasidefinite" in r.getMessage() for r in caplog.records)
