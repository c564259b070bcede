"""The MPCs stand on their own: no PID module behind them, no linear MPC inside the NMPC."""

import ast
from pathlib import Path

import numpy as np
import pytest

import rotoropt
from rotoropt.analysis._trim import trim
from rotoropt.mpc import LinearMpc, NonlinearMpc
from rotoropt.mpc._actuator import actuator_lag
from rotoropt.pid._gains import default_gains

_PACKAGE = Path(rotoropt.__file__).parent
_MPC_MODULES = sorted((_PACKAGE / "mpc").glob("*.py"))
_PID_MODULES = {"pid", "_gains", "_law", "_mixer"}


def _imported(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            names.update(node.module.split("."))
        elif isinstance(node, ast.Import):
            for alias in node.names:
                names.update(alias.name.split("."))
    return names


@pytest.mark.parametrize("path", _MPC_MODULES, ids=lambda p: p.name)
def test_mpc_modules_do_not_import_the_pid(path):
    assert not _imported(path) & _PID_MODULES


def test_the_scan_sees_an_import():
    """The scan above finds imports: it would catch one of the PID's modules."""
    assert "pid" in _imported(_PACKAGE / "sim" / "_fly.py")


@pytest.mark.parametrize("name", rotoropt.preset_names())
def test_speed_loop_gain_is_the_pids_default(models, name):
    """The MPC's own speed-loop gain is the one fly's speed loop uses without gains
    (default_gains' motor_p): the same rule on the same motor time constant. Both
    linearise the same motor (the MPC through the model's voltage Jacobian, the PID from
    the motor constants), so they agree to rounding (1 ulp on one preset)."""
    model = models(name)
    lag = actuator_lag(model, trim(model))
    assert lag.gain == pytest.approx(float(default_gains(model, dt=1e-3)["motor_p"]), rel=1e-14)


def test_nmpc_holds_no_linear_mpc(models):
    """The NMPC takes the hover model, terminal weight and box from the hover model
    itself; they are those of a linear MPC with the same config."""
    model = models("crazyflie")
    nmpc = NonlinearMpc(model, compiled=False, riccati=False)
    assert not any(isinstance(value, LinearMpc) for value in vars(nmpc).values())
    linear = LinearMpc(model, compiled=False)
    np.testing.assert_array_equal(nmpc.terminal, linear.terminal)
    np.testing.assert_array_equal(nmpc.hover.a, linear.hover.a)
    np.testing.assert_array_equal(nmpc.hover.lag.time_constant, linear.hover.lag.time_constant)


def test_nmpc_refuses_a_box_without_hover(models):
    with pytest.raises(ValueError, match="hover rotor speeds"):
        NonlinearMpc(models("crazyflie"), config=rotoropt.MpcConfig(omega_min=1e5))
