"""Bad input gets a clear one-line error naming the problem, before any work starts.

The CLI runs in-process (``main``); the expensive builders (closed loop, tuning problem,
C code generation) are replaced by traps, so a case that starts working before it
refuses fails loudly instead of running for a minute.
"""

from __future__ import annotations

import math

import pytest
from bad_inputs import CLI_CASES
from cli_helpers import exit_code

import rotoropt
from rotoropt.export import _c_code as _export
from rotoropt.sim import _closed_loop as _closed_loop
from rotoropt.tuning import _tune as _tuning

# The quad every API case uses: a Model built once for the module (an API-only cost).
QUAD = "crazyflie"


class WorkStarted(AssertionError):
    """Raised by the traps: the command got past its checks without refusing."""


@pytest.fixture
def traps(monkeypatch):
    def trap(*args, **kwargs):
        raise WorkStarted("the expensive part started before the input was refused")

    monkeypatch.setattr(_closed_loop.ClosedLoop, "for_gains", classmethod(trap))
    monkeypatch.setattr(_tuning, "tuning_problem", trap)
    monkeypatch.setattr(_export, "dynamics_functions", trap)


@pytest.fixture
def tmp(tmp_path):
    (tmp_path / "dir").mkdir()
    (tmp_path / "file.txt").write_text("a file\n")
    (tmp_path / "broken.toml").write_text("mass = = 1\n")
    (tmp_path / "gains-bad.toml").write_text("[nonsense]\nx = 1\n")
    return tmp_path


@pytest.mark.parametrize(("argv", "fragment"), CLI_CASES, ids=lambda v: " ".join(v)[:60])
def test_cli_refuses_cleanly_before_work(traps, tmp, capsys, argv, fragment):
    before = sorted(p.name for p in tmp.rglob("*"))
    status = exit_code([a.replace("{tmp}", str(tmp)) for a in argv])
    err = capsys.readouterr().err
    assert status == 2
    assert fragment in err
    assert "Traceback" not in err
    message = [line for line in err.splitlines() if "error:" in line]
    assert len(message) == 1  # one line saying what is wrong (after argparse's usage)
    assert sorted(p.name for p in tmp.rglob("*")) == before  # nothing written, nothing left


def _fly(**kwargs):
    options = {"duration": 1.0, **kwargs}
    reference = options.pop("reference", rotoropt.references.hold((0, 0, -1)))
    return rotoropt.fly(QUAD, reference, **options)


API_CASES = [
    ("fly dt=0", lambda: _fly(dt=0), "dt = 0: must be a positive time"),
    ("fly dt=-1", lambda: _fly(dt=-1e-3), "dt = -0.001"),
    ("fly dt=nan", lambda: _fly(dt=math.nan), "dt = nan"),
    ("fly duration=0", lambda: _fly(duration=0), "duration = 0"),
    ("fly duration=str", lambda: _fly(duration="5"), "duration = '5'"),
    ("fly duration=1e9", lambda: _fly(duration=1e9), "steps: more than"),
    ("fly reference=None", lambda: _fly(reference=None), "reference = None"),
    ("fly disturbances=str", lambda: _fly(disturbances="wind"), "expected a Disturbances"),
    (
        "fly fault on rotor 4",
        lambda: _fly(
            disturbances=rotoropt.Disturbances(faults=(rotoropt.disturbances.RotorFault(4),))
        ),
        "has rotors 0..3",
    ),
    (
        "fly fault after the end",
        lambda: _fly(
            disturbances=rotoropt.Disturbances(faults=(rotoropt.disturbances.RotorFault(0, 3.0),))
        ),
        "would never happen",
    ),
    (
        "fly gust after the end",
        lambda: _fly(
            disturbances=rotoropt.Disturbances(gust=rotoropt.disturbances.Gust((1, 0, 0), 2.0))
        ),
        "starts after the 1 s flight",
    ),
    ("fly x0 shape", lambda: _fly(x0=[0.0] * 5), "x0 = "),
    ("fly x0 nan", lambda: _fly(x0=[math.nan] * 12), "x0 = "),
    ("fly controller", lambda: _fly(controller="lqr"), "controller = 'lqr'"),
    (
        "fly vehicle=None",
        lambda: rotoropt.fly(None, rotoropt.references.hold(), duration=1),
        "vehicle = ",
    ),
    ("default_gains dt=-1", lambda: rotoropt.default_gains(QUAD, dt=-1), "dt = -1"),
    ("default_gains dt=0", lambda: rotoropt.default_gains(QUAD, dt=0), "dt = 0"),
    ("default_gains rate", lambda: rotoropt.default_gains(QUAD, outer_rate=0), "outer_rate"),
    ("trim yaw=90", lambda: rotoropt.trim(QUAD, yaw=90), "more than a full turn"),
    ("trim heading=-7", lambda: rotoropt.trim(QUAD, heading=-7), "more than a full turn"),
    ("trim yaw=nan", lambda: rotoropt.trim(QUAD, yaw=math.nan), "finite angle"),
    ("hold yaw=90", lambda: rotoropt.references.hold((0, 0, -1), yaw=90), "math.radians(90"),
    (
        "min_snap yaw=90",
        lambda: rotoropt.references.min_snap([(0, 0, -1), (1, 0, -1)], [0, 2], yaw=90),
        "math.radians(90",
    ),
    (
        "step start_yaw=-10",
        lambda: rotoropt.references.step((1, 0, 0), start_yaw=-10),
        "start_yaw = -10",
    ),
    (
        "waypoints yaw=45",
        lambda: rotoropt.references.waypoints([(0, 0, 0), (1, 0, 0)], yaw=45),
        "45",
    ),
    ("trim vehicle=123", lambda: rotoropt.trim(123), "vehicle = 123"),
    ("trim unknown preset", lambda: rotoropt.trim("nope"), "neither a vehicle file"),
    ("tune duration=-1", lambda: rotoropt.tune_pid(QUAD, duration=-1), "duration = -1"),
    ("tune duration=0", lambda: rotoropt.tune_pid(QUAD, duration=0), "duration = 0"),
    ("tune ms_max=1", lambda: rotoropt.tune_pid(QUAD, ms_max=1.0), "at least 1"),
    ("tune ms_max=-1", lambda: rotoropt.tune_pid(QUAD, ms_max=-1), "ms_max = -1"),
    ("tune max_iter=-3", lambda: rotoropt.tune_pid(QUAD, max_iter=-3), "max_iter = -3"),
    ("tune max_iter=2.5", lambda: rotoropt.tune_pid(QUAD, max_iter=2.5), "max_iter = 2.5"),
    ("tune objective", lambda: rotoropt.tune_pid(QUAD, objective="iae"), "objective = 'iae'"),
    ("tune dt>duration", lambda: rotoropt.tune_pid(QUAD, duration=1, dt=2), "shorter than"),
    ("tune bound_factor", lambda: rotoropt.tune_pid(QUAD, bound_factor=1), "bound_factor = 1"),
]


@pytest.mark.parametrize(("label", "call", "fragment"), API_CASES, ids=[c[0] for c in API_CASES])
def test_api_refuses_cleanly_before_work(traps, label, call, fragment):
    with pytest.raises(ValueError) as error:
        call()
    assert fragment in str(error.value)
    assert "\n" not in str(error.value)
