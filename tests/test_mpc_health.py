"""Rotor health in the MPCs (issue #11, point 3): a failed rotor is the healthy model
with its input pinned, the references are solved over the healthy rotors, and fly
passes the health signal to Python controllers."""

import numpy as np
import pytest

import rotoropt
from rotoropt.model._resolve import as_model
from rotoropt.mpc import LinearMpc, NonlinearMpc
from rotoropt.mpc._health import health_plan


@pytest.fixture(scope="module")
def hexa_mpc(models):
    return LinearMpc(models("hexacopter"), compiled=False)


def _box(mpc):
    return mpc.qp.box


def test_healthy_plan_is_the_hover_model(hexa_mpc):
    plan = health_plan(hexa_mpc.hover, np.ones(6), _box(hexa_mpc))
    np.testing.assert_allclose(plan.feedforward, hexa_mpc.hover.feedforward, atol=1e-12)
    assert not plan.failed.any() and plan.yaw_authority
    assert np.all(plan.offset == 0) and np.all(plan.pinned == 0)


def test_hexacopter_failure_stops_the_opposite_rotor(hexa_mpc):
    """PNPNPN, rotor 1 failed: the only hover with balanced roll, pitch and yaw stops
    rotor 4 too, and rotors 2, 3, 5, 6 carry 6/4 of their hover thrust each, so their
    relative speed-squared input is exactly 0.5. Yaw authority is then one-sided."""
    health = np.ones(6)
    health[0] = 0.0
    plan = health_plan(hexa_mpc.hover, health, _box(hexa_mpc))
    hover_inputs = plan.feedforward[2:] @ -plan.offset + plan.pinned
    # 1e-9: a pseudo-inverse of a well-conditioned 6 x 7 matrix, round-off only.
    np.testing.assert_allclose(hover_inputs, [-1.0, 0.5, 0.5, -1.0, 0.5, 0.5], atol=1e-9)
    # ... and the hover stays level (roll and pitch references zero).
    np.testing.assert_allclose(plan.feedforward[:2] @ -plan.offset, [0.0, 0.0], atol=1e-9)
    assert plan.high[0] == plan.low[0] == -1.0 and plan.high[1] == hexa_mpc.qp.box[1][1]
    assert not plan.yaw_authority


def test_health_plan_refuses_nonsense(hexa_mpc):
    with pytest.raises(ValueError, match="6 finite numbers"):
        health_plan(hexa_mpc.hover, np.ones(4), _box(hexa_mpc))
    with pytest.raises(ValueError, match="every rotor has failed"):
        health_plan(hexa_mpc.hover, np.zeros(6), _box(hexa_mpc))


class _Recorder:
    """A hover controller that records the health signals fly gives it."""

    rate = 50.0

    def __init__(self, model):
        self.omega = rotoropt.trim(model).rotor_speed
        self.calls = []
        self.t = 0.0

    def reset(self, model, x0):
        self.calls.clear()

    def set_rotor_health(self, health):
        self.calls.append((self.t, health.tolist()))

    def __call__(self, t, state, row):
        self.t = t + 1.0 / self.rate  # the time of the next call
        return self.omega


def test_fly_passes_health_when_it_changes(models):
    model = models("hexacopter")
    recorder = _Recorder(model)
    faults = (rotoropt.disturbances.RotorFault(2, at=0.5, effectiveness=0.25),)
    rotoropt.fly(
        model,
        rotoropt.references.hold((0, 0, -1)),
        controller=recorder,
        duration=1.0,
        disturbances=rotoropt.Disturbances(faults=faults),
        motors=False,
    )
    assert recorder.calls == [
        (0.0, [1.0] * 6),
        (0.5, [1.0, 1.0, 0.25, 1.0, 1.0, 1.0]),
    ]


@pytest.mark.parametrize("kind", [LinearMpc, NonlinearMpc])
def test_rotor_failure_held_within_2_mm(models, kind):
    """The comparison study's rotor failure (full setting: 6 s, rotor 1 fails at 1 s) as
    shipped: RMSE <= 2 mm (issue #11's goal; 17 and 68 mm without the health signal),
    the vehicle's heading left free, rotor 4 stopped: under 1 % of rotor 2's thrust (the
    NMPC's exact QP answer, from the Riccati route with the pinned inputs, keeps rotor 4
    0.6 % of its hover input above the bottom of its box, 40 rad/s or 0.4 % of the
    thrust; OSQP's answers to its 1e-3 tolerance sat on the bound)."""
    model = models("hexacopter")
    reference = rotoropt.references.hold((0.0, 0.0, -1.0))
    mpc = kind(model, reference=reference)
    flight = rotoropt.fly(
        model,
        reference,
        controller=mpc,
        duration=6.0,
        disturbances=rotoropt.Disturbances(faults=(rotoropt.disturbances.RotorFault(0, at=1.0),)),
    )
    assert flight.metrics().rmse <= 2e-3
    assert flight.controller_info["failures"] == 0
    assert flight.state[-1, 12 + 3] ** 2 < 0.01 * flight.state[-1, 12 + 1] ** 2


@pytest.mark.parametrize("kind", [LinearMpc, NonlinearMpc])
def test_mpcs_take_a_preset_name(kind):
    """As every entry point (issue #14): a preset name gives the memoised Model."""
    mpc = kind("crazyflie", compiled=False)
    assert mpc.model is as_model("crazyflie")
    with pytest.raises(rotoropt.errors.VehicleError, match="vehicle_or_model = 42"):
        kind(42)
