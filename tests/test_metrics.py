"""Flight metrics against analytic step responses and simple signals."""

import numpy as np
import pytest

from rotoropt.sim import FlightMetrics, flight_metrics


def _metrics(t, position, reference=None, **options):
    n = len(t)
    reference = np.zeros((n, 3)) if reference is None else reference
    defaults = dict(power=np.zeros(n), current=np.zeros((n, 4)), saturated=np.zeros(n, bool))
    return flight_metrics(t, position, reference, **(defaults | options))


def test_first_order_settling_time_is_tau_ln50():
    tau = 0.4
    t = np.linspace(0.0, 5.0, 5001)
    direction = np.array([0.6, 0.0, -0.8])  # a unit step up and north
    p = np.outer(1.0 - np.exp(-t / tau), direction)
    m = _metrics(t, p, np.tile(direction, (len(t), 1)), step_from=(0, 0, 0), step_to=direction)
    # Linear interpolation between samples 1 ms apart: error dt^2 |d''| / 8 relative to the
    # slope, ~1e-7 s here.
    assert m.settling_time == pytest.approx(tau * np.log(50.0), abs=1e-6)
    assert m.overshoot == 0.0  # monotonic response


@pytest.mark.parametrize("zeta", [0.2, 0.5, 0.7])
def test_second_order_overshoot(zeta):
    wn = 4.0
    wd = wn * np.sqrt(1 - zeta**2)
    t = np.linspace(0.0, 10.0, 20001)
    shape = 1 - np.exp(-zeta * wn * t) * (
        np.cos(wd * t) + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * t)
    )
    start, target = np.array([1.0, 1.0, -1.0]), np.array([1.0, 3.0, -1.0])
    p = start + np.outer(shape, target - start)
    m = _metrics(t, p, np.tile(target, (len(t), 1)), step_from=start, step_to=target)
    # The peak is sampled 0.5 ms apart: the missed height is at most |d''| dt^2 / 8 ~ 1e-7.
    assert m.overshoot == pytest.approx(np.exp(-zeta * np.pi / np.sqrt(1 - zeta**2)), abs=1e-6)
    assert m.settling_time is not None and m.settling_time > 0


def test_rmse_and_max_error_of_a_constant_offset():
    t = np.linspace(0.0, 2.0, 101)
    reference = np.tile([1.0, 2.0, -3.0], (101, 1))
    m = _metrics(t, reference + [0.03, 0.0, -0.04], reference)
    assert m.rmse == pytest.approx(0.05, rel=1e-12)
    assert m.max_error == pytest.approx(0.05, rel=1e-12)
    assert m.settling_time is None and m.overshoot is None  # not a step


def test_energy_of_constant_power_and_peak_current():
    t = np.linspace(0.0, 3.0, 31)
    current = np.full((31, 4), 2.0)
    current[10, 2] = -7.5  # regenerative spike: the magnitude counts
    current[20, 1] = 6.0
    m = _metrics(t, np.zeros((31, 3)), power=np.full(31, 150.0), current=current)
    assert m.energy == pytest.approx(450.0, rel=1e-12)
    assert m.peak_current == 7.5


def test_saturated_fraction():
    t = np.linspace(0.0, 1.0, 10)
    saturated = np.zeros((10, 4), bool)
    saturated[2, 0] = saturated[2, 3] = saturated[7, 1] = True
    assert _metrics(t, np.zeros((10, 3)), saturated=saturated).saturated_fraction == 0.2
    one_d = np.array([1, 1, 1, 0, 0, 0, 0, 0, 0, 0], bool)
    assert _metrics(t, np.zeros((10, 3)), saturated=one_d).saturated_fraction == pytest.approx(0.3)


def test_settling_never_and_always():
    t = np.linspace(0.0, 1.0, 11)
    target = np.array([1.0, 0, 0])
    never = _metrics(t, np.outer(t * 0.5, target), step_from=(0, 0, 0), step_to=target)
    assert never.settling_time is None
    always = _metrics(t, np.tile(target, (11, 1)), step_from=(0, 0, 0), step_to=target)
    assert always.settling_time == 0.0
    zero_step = _metrics(t, np.zeros((11, 3)), step_from=target, step_to=target)
    assert zero_step.settling_time is None and zero_step.overshoot is None


def test_to_dict_keys():
    m = FlightMetrics(0.1, 0.2, None, 0.05, 10.0, 3.0, 0.0)
    d = m.to_dict()
    assert list(d) == [
        "rmse",
        "max_error",
        "settling_time",
        "overshoot",
        "energy",
        "saturated_fraction",
        "peak_current",
    ]
    assert d["settling_time"] is None and d["peak_current"] == 3.0


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (dict(time=np.array([0.0, 0.0, 1.0])), "increasing"),
        (dict(position=np.zeros((3, 2))), "position must have shape"),
        (dict(position=np.full((3, 3), np.nan)), "position must be finite"),
        (dict(power=np.zeros(2)), "power"),
        (dict(current=np.zeros((2, 4))), "current"),
        (dict(saturated=np.zeros(4, bool)), "saturated"),
        (dict(band=0.0), "band"),
        (dict(step_to=(1, 0, 0)), "both"),
    ],
)
def test_bad_input(change, match):
    arguments = (
        dict(
            time=np.array([0.0, 0.5, 1.0]),
            position=np.zeros((3, 3)),
            reference_position=np.zeros((3, 3)),
            power=np.zeros(3),
            current=np.zeros(3),
            saturated=np.zeros(3, bool),
        )
        | change
    )
    time, position, reference = (
        arguments.pop(k) for k in ("time", "position", "reference_position")
    )
    with pytest.raises(ValueError, match=match):
        flight_metrics(time, position, reference, **arguments)
