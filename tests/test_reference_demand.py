"""What a reference asks of a vehicle (issue #11 point 5): tilt and thrust against the
flatness relations of a point mass, and the time scaling that brings it within limits."""

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import rotoropt
from rotoropt.cli import main
from rotoropt.references import TimeScaled, feasible_time_scale, reference_demand


@pytest.fixture(scope="module")
def crazyflie(models):
    return models("crazyflie")


def _steady_tilt(radius, period, g):
    """A level circle's combined tilt: tan(tilt) = r omega^2 / g."""
    return math.atan(radius * (2 * math.pi / period) ** 2 / g)


@settings(max_examples=20, deadline=None)
@given(radius=st.floats(0.2, 3.0), period=st.floats(2.0, 10.0))
def test_circle_tilt_is_the_centripetal_one(crazyflie, radius, period):
    """After its ramp a circle asks exactly atan(r omega^2 / g); the ramp never more
    (its angular rate rises monotonically to omega)."""
    reference = rotoropt.references.circle(radius, period)
    demand = reference_demand(crazyflie, reference, 3 * period, tilt_limit=1.5)
    expected = _steady_tilt(radius, period, crazyflie.vehicle.gravity)
    assert demand.max_tilt == pytest.approx(expected, rel=1e-9, abs=1e-12)


def test_hover_thrust_fraction(crazyflie):
    """A hold asks m g of the full thrust sum_i kT_i omega_max_i^2."""
    demand = reference_demand(crazyflie, rotoropt.references.hold((0, 0, -1)), 1.0)
    full = np.sum(crazyflie.k_thrust * crazyflie.omega_max**2)
    weight = crazyflie.vehicle.mass * crazyflie.vehicle.gravity
    assert demand.max_thrust_fraction == pytest.approx(weight / full, rel=1e-12)
    assert demand.max_tilt == 0.0 and demand.feasible


def test_time_scaled_circle_is_the_slower_circle(crazyflie):
    """circle(r, P) flown k times slower is circle(r, k P) with a k times longer ramp."""
    k, times = 1.7, np.linspace(0, 12, 97)
    slow = TimeScaled(rotoropt.references.circle(1.0, 4.0), k).sample(times).as_array()
    direct = rotoropt.references.circle(1.0, 4.0 * k, ramp=4.0 * k).sample(times).as_array()
    np.testing.assert_allclose(slow, direct, rtol=1e-12, atol=1e-12)


def test_feasible_time_scale_of_a_circle(crazyflie):
    """Accelerations scale as 1/k^2, so a circle asking tilt T > limit L needs exactly
    k^2 = tan(T) / tan(L); the bisection gets it to its 1e-3 tolerance, from above."""
    reference = rotoropt.references.circle(1.0, 2.0)  # about 63.6 deg on a level circle
    limit = math.radians(35.0)
    assert not reference_demand(crazyflie, reference, 6.0, tilt_limit=limit).feasible
    k = feasible_time_scale(crazyflie, reference, 6.0, tilt_limit=limit, thrust_limit=1.0)
    tilt = _steady_tilt(1.0, 2.0, crazyflie.vehicle.gravity)
    exact = math.sqrt(math.tan(tilt) / math.tan(limit))
    assert exact <= k <= exact * (1 + 1e-3)
    slowed = reference_demand(crazyflie, TimeScaled(reference, k), 6.0 * k, thrust_limit=1.0)
    assert slowed.feasible


def test_bad_arguments_are_refused(crazyflie):
    hold = rotoropt.references.hold()
    with pytest.raises(ValueError, match="duration = -1"):
        reference_demand(crazyflie, hold, -1.0)
    with pytest.raises(ValueError, match="tilt_limit = 2"):
        reference_demand(crazyflie, hold, 1.0, tilt_limit=2.0)
    with pytest.raises(ValueError, match="factor = 0"):
        TimeScaled(hold, 0.0)


def test_cli_warns_and_slows_an_infeasible_figure_eight(capsys):
    """A fast figure-eight asks more tilt than 35 deg: fly says so on stderr
    (stdout stays one JSON line); --time-scale auto flies it within the limits."""
    argv = ["fly", "crazyflie", "--trajectory", "figure8", "--radius", "1", "--period", "2"]
    argv += ["--duration", "3", "--json"]  # past the 2 s ramp
    assert main(argv) == 0
    out, err = capsys.readouterr()
    json.loads(out)
    assert "NOT feasible" in err
    assert main([*argv, "--time-scale", "auto"]) == 0
    assert "NOT feasible" not in capsys.readouterr().err
    assert main([*argv, "--time-scale", "0.5"]) == 2
    assert "--time-scale 0.5" in capsys.readouterr().err


class _Opaque:
    """A reference seen only through ``sample`` (not a rotoropt Step)."""

    def __init__(self, inner):
        self.inner = inner

    def sample(self, time):
        return self.inner.sample(time)


def test_jumps_are_named_and_corners_are_not(crazyflie):
    """A step's position jump is found from the samples alone (at 1 s) or from the Step
    (at 0 s, where no pair of samples straddles it); a waypoint corner, where only the
    velocity jumps, and smooth curves are not jumps."""
    late = rotoropt.references.step((2, 0, -1), start=(0, 0, -1), at=1.0)
    assert reference_demand(crazyflie, _Opaque(late), 3.0).jump_time == pytest.approx(1.0)
    now = reference_demand(crazyflie, rotoropt.references.step((2, 0, -1), start=(0, 0, -1)), 3.0)
    assert now.jump_time == 0.0 and "jumps at t = 0.00 s" in now.summary()
    corner = rotoropt.references.waypoints([(0, 0, -1), (1, 0, -1), (1, 1, -1)], speed=1.0)
    assert reference_demand(crazyflie, corner, 3.0).jump_time is None
    assert (
        reference_demand(crazyflie, rotoropt.references.figure_eight(1.0, 5.0), 10.0).jump_time
        is None
    )
