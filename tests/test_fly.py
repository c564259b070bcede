"""Closed-loop flights with the default PID on every preset and on test vehicles resembling no
preset: steps, yaw, saturation without wind-up, wind, rotor failures, Python controllers, batches,
results and errors. All on CasADi's SX virtual machine (compiled runs: test_codegen.py)."""

import math

import numpy as np
import pytest

import rotoropt
from rotoropt.disturbances._models import Disturbances, RotorFault
from rotoropt.errors import GimbalLockError, SimulationError
from rotoropt.pid._gains import default_gains
from rotoropt.references import circle, hold, step
from rotoropt.sim._batch import fly_batch
from rotoropt.sim._fly import Controller, fly

VEHICLES = [
    *rotoropt.preset_names(),
    "fly_uneven_quad",
    "fly_products_inertia",
    "fly_hex_ppnnpn",
    "fly_octo",
]


def _fly(model, reference, **options):
    options.setdefault("compiled", False)
    return fly(model, reference, **options)


@pytest.mark.parametrize("name", VEHICLES)
def test_unit_steps_settle_without_overshoot(models, name):
    model = models(name)
    for target in ((1.0, 0, 0), (0, 1.0, 0), (0, 0, -1.0)):
        result = _fly(model, step(target), duration=5.0)
        m = result.metrics()
        assert m.settling_time is not None and m.settling_time < 4.0, (target, m)
        assert m.overshoot < 0.10, (target, m)
        assert np.all(np.isfinite(result.state))


@pytest.mark.parametrize("name", VEHICLES)
def test_yaw_step_of_90_degrees_settles(models, name):
    yaw = math.pi / 2
    result = _fly(models(name), step((0, 0, 0), yaw=yaw, start_yaw=0.0), duration=6.0)
    error = np.abs(np.angle(np.exp(1j * (result["psi"] - yaw))))
    outside = np.nonzero(error > 0.02 * yaw)[0]
    settled = result.time[outside[-1] + 1]
    assert settled < 4.0
    assert np.max(result["psi"]) < yaw * 1.10  # overshoot under 10 %
    # Position held while turning (yaw moment is the lowest priority, never costs thrust).
    assert np.max(result.position_error) < 0.05


@pytest.mark.parametrize("name", ["hummingbird", "tarot-t18", "fly_hex_ppnnpn"])
@pytest.mark.parametrize("target", [(10.0, 0, 0), (0, 0, -10.0)])
def test_large_step_saturates_without_wind_up(models, name, target):
    model = models(name)
    gains = default_gains(model)
    result = _fly(model, step(target), duration=9.0)
    m = result.metrics()
    assert m.overshoot < 0.10 and m.settling_time < 6.0, m
    # The limits were hit: speed (and tilt, horizontally) at their bounds on the way.
    velocity_ref = result.internals["velocity_ref"]
    if target[0]:
        assert np.max(np.linalg.norm(velocity_ref[:, :2], axis=1)) > 0.99 * gains["max_speed_xy"]
        tilt = np.arccos(np.cos(result["phi"]) * np.cos(result["theta"]))
        assert np.max(tilt) > 0.95 * gains["max_tilt"]
    else:
        assert np.min(velocity_ref[:, 2]) < -0.99 * gains["max_climb"]


def test_constant_wind_leaves_no_steady_state_error(models):
    # Hummingbird: body and rotor drag, so a 5 m/s wind makes a force the integrators must carry.
    result = _fly(
        models("hummingbird"),
        hold((0, 0, -1)),
        disturbances=Disturbances(wind=(5.0, 0, 0)),
        duration=25.0,
    )
    last = result.time > 24.0
    assert np.max(result.position_error[last]) < 0.01
    assert np.degrees(abs(result["theta"][-1])) > 5  # leaning into the wind


def test_ppnnpn_hexacopter_keeps_altitude_after_a_rotor_fails(models):
    fault = Disturbances(faults=(RotorFault(0, at=1.0, effectiveness=0.0),))
    result = _fly(models("fly_hex_ppnnpn"), hold((0, 0, -2)), disturbances=fault, duration=6.0)
    assert np.max(np.abs(result["z"] + 2)) < 0.05
    assert np.max(result.position_error) < 0.1
    assert np.all(result.rotor_command[result.time > 1.02, 0] <= result.omega_min[0] + 1e-9)


def test_pnpnpn_hexacopter_may_lose_yaw_but_does_not_crash(models):
    fault = Disturbances(faults=(RotorFault(2, at=0.5, effectiveness=0.0),))
    result = _fly(models("hexacopter"), hold((0, 0, -2)), disturbances=fault, duration=5.5)
    assert np.max(np.abs(result["z"] + 2)) < 0.5
    tilt = np.arccos(np.cos(result["phi"]) * np.cos(result["theta"]))
    assert np.max(tilt) < math.radians(30)


def test_result_columns_exports_and_metrics(models, tmp_path):
    result = _fly(models("crazyflie"), circle(0.5, 4.0), duration=2.0)
    n_rows = result.time.size
    assert n_rows == 2001 and result.state.shape == (n_rows, 16)
    for array in result.columns().values():
        assert array.shape == (n_rows,) and np.all(np.isfinite(array))
    np.testing.assert_allclose(np.diff(result.energy), result.power[:-1] * 1e-3, rtol=1e-12)
    assert np.all(result.rotor_command >= result.omega_min - 1e-9)
    assert np.all(result.rotor_command <= result.omega_max + 1e-9)
    assert np.all(result.voltage >= 0) and np.all(result.voltage <= result.v_max + 1e-12)
    csv = np.genfromtxt(result.to_csv(tmp_path / "f.csv"), delimiter=",", names=True)
    np.testing.assert_allclose(csv["theta"], result["theta"], rtol=1e-9, atol=1e-12)
    npz = np.load(result.to_npz(tmp_path / "f.npz"))
    np.testing.assert_array_equal(npz["Omega_cmd_2"], result["Omega_cmd_2"])
    metrics = result.metrics().to_dict()
    assert set(metrics) >= {
        "rmse",
        "max_error",
        "settling_time",
        "overshoot",
        "energy",
        "saturated_fraction",
    }
    assert metrics["energy"] > 0 and metrics["settling_time"] is None
    from rotoropt.plotting import plot_flight

    assert plot_flight(result, path=tmp_path / "f.png") is not None
    assert (tmp_path / "f.png").stat().st_size > 1000
    with pytest.warns(DeprecationWarning, match="rotoropt.plotting.plot_flight"):
        assert result.plot() is not None  # the old method, for one release


def test_ideal_actuators(models):
    result = _fly(models("hummingbird"), step((1.0, 0, 0)), duration=4.0, motors=False)
    assert result.state.shape[1] == 12 and result.metrics().settling_time < 4.0
    np.testing.assert_array_equal(result.rotor_speed, result.rotor_command)


def test_diverging_run_stops_with_time_and_state(models):
    # Tumbling nose-up at 30 rad/s from 80 deg: the pitch passes 90 deg before any control acts.
    x0 = np.zeros(12)
    x0[7], x0[10] = math.radians(80), 30.0
    with pytest.raises(SimulationError, match=r"stopped at t = [0-9.]+ s \(gimbal lock\)"):
        _fly(models("hummingbird"), hold(), duration=1.0, x0=x0)

    class Flip(_HoverPd):
        def __call__(self, t, measured, reference):
            return self.hover * np.array([0.2, 1.5, 1.5, 0.2])  # right rotors fast: rolls left

    with pytest.raises(SimulationError, match=r"stopped at t = [0-9.]+ s .*last good") as info:
        _fly(models("hummingbird"), hold(), controller=Flip(), duration=20.0)
    assert 0 < info.value.time < 20.0


def test_gimbal_locked_start_is_rejected(models):
    x0 = np.zeros(12)
    x0[7] = math.pi / 2
    with pytest.raises(GimbalLockError, match="x0"):
        _fly(models("hummingbird"), hold(), duration=1.0, x0=x0)


class _HoverPd:
    """A tiny Python controller: hover speeds plus a PD on altitude (a protocol test)."""

    rate = 50.0

    def set_reference(self, reference):
        self.reference = reference

    def reset(self, model, x0):
        self.hover = rotoropt.analysis.hover_rotor_speeds(model)
        self.calls = 0

    def __call__(self, t, measured, reference):
        self.calls += 1
        down_speed = measured[5]  # body w ~ vertical speed near level
        error = reference[2] - measured[2]
        return self.hover * (1 - 0.05 * error + 0.02 * down_speed)

    def internals(self):
        return {"calls": self.calls}


def test_python_controller_through_the_protocol(models):
    controller = _HoverPd()
    assert isinstance(controller, Controller)
    result = _fly(
        models("hummingbird"),
        hold((0, 0, -1)),
        controller=controller,
        duration=2.0,
        x0=[0, 0, -0.8, 0, 0, 0, 0, 0, 0, 0, 0, 0],
    )
    assert controller.reference is not None
    assert result.controller_info == {"calls": 100}
    assert result.controller == "_HoverPd"
    assert abs(result["z"][-1] + 1) < abs(-0.8 + 1)  # moves towards the altitude reference


def test_python_controller_bad_output_is_reported(models):
    class Broken(_HoverPd):
        def __call__(self, t, measured, reference):
            return np.array([1.0, np.nan])

    with pytest.raises(SimulationError, match="expected 4 finite rotor speeds"):
        _fly(models("hummingbird"), hold(), controller=Broken(), duration=0.1)


def test_batch_equals_single_flights_and_monte_carlo(models):
    model = models("hummingbird")
    references = [step((1.0, 0, 0)), step((0, 0, -1.0)), circle(0.5, 3.0)]
    batch = fly_batch(model, references, duration=2.0, compiled=False)
    assert batch.state.shape == (3, 201, 16)
    for b, reference in enumerate(references):
        single = _fly(model, reference, duration=2.0)
        # Same Function, same inputs: identical to rounding (1e-12 m).
        np.testing.assert_allclose(batch.state[b], single.state[::10], rtol=0, atol=1e-12)
        np.testing.assert_allclose(batch.energy[b, -1], single.energy[-1], rtol=1e-12)
    rng = np.random.default_rng(7)
    nominal = model.parameters.values
    plants = np.tile(nominal, (8, 1))
    plants[:, 0] *= 1 + 0.2 * rng.uniform(-1, 1, 8)  # mass +-20 %, controller keeps nominal
    dispersed = fly_batch(
        model, step((0, 0, -1.0)), parameters=plants, duration=8.0, compiled=False
    )
    final = dispersed.state[:, -1, 2]
    assert np.max(np.abs(final + 1.0)) < 0.02  # integral action absorbs the mass error
    assert len(dispersed.metrics()) == 8


def test_batch_over_several_chunks_with_time_varying_inputs(models, monkeypatch):
    # Chunks of 7 periods (and a remainder of 3): each chunk must pick up every input at
    # the right flight and period and carry the states on. Gust, rotor fault and noise vary
    # in time and differ per flight, so a mixed-up column shows as a different path.
    import rotoropt.sim._batch as batch_module

    monkeypatch.setattr(batch_module, "CHUNK_COLUMNS", 3 * 7)
    model = models("hummingbird")
    disturbances = [
        Disturbances(
            gust=rotoropt.disturbances.Gust(amplitude=(3.0, 0, 0), start=0.05, duration=0.1)
        ),
        Disturbances(faults=RotorFault(rotor=2, at=0.12, effectiveness=0.8)),
        Disturbances(noise=rotoropt.disturbances.SensorNoise(position=1e-3), seed=3),
    ]
    references = [step((1.0, 0, 0)), hold(), circle(0.5, 3.0)]
    batch = fly_batch(model, references, disturbances=disturbances, duration=0.17, compiled=False)
    assert batch.state.shape == (3, 18, 16)
    for b in range(3):
        single = _fly(model, references[b], disturbances=disturbances[b], duration=0.17)
        # Same Function, same inputs: identical to rounding (1e-12 m).
        np.testing.assert_allclose(batch.state[b], single.state[::10], rtol=0, atol=1e-12)
        np.testing.assert_allclose(batch.energy[b, -1], single.energy[-1], rtol=1e-12)


def test_batch_names_the_flight_that_diverges(models):
    model = models("hummingbird")
    plants = np.tile(model.parameters.values, (3, 1))
    # A negative pitch inertia turns the pitch-rate loop into positive feedback.
    plants[1, model.parameters.index("I_yy")] *= -1.0
    with pytest.raises(SimulationError, match=r"hummingbird \(flight 1\) stopped at t = "):
        fly_batch(model, step((1.0, 0, 0)), parameters=plants, duration=5.0, compiled=False)


def test_batch_rejects_mixed_structures(models):
    with pytest.raises(ValueError, match="differs in structure"):
        fly_batch(
            [models("hummingbird"), models("hexacopter")], hold(), duration=0.1, compiled=False
        )


def test_crazyflie_circle_tracks_within_a_centimetre():
    """Issue 6's acceptance line for the PID: radius 1 m at 0.2 Hz on the Crazyflie without
    aerodynamic effects, default gains, motor dynamics. Velocity, acceleration and the
    attitude-rate (jerk) feed-forward leave only the one-outer-period delay of the jerk
    estimate, well under 1 cm (measured ~0.8 mm)."""
    vehicle = rotoropt.load_vehicle("crazyflie").replace(aero=rotoropt.vehicle.Aero())
    flight = rotoropt.fly(vehicle, rotoropt.references.circle(1.0, 5.0), duration=15.0)
    assert flight.metrics().rmse < 0.01


@pytest.mark.parametrize(
    ("name", "radius", "period", "duration", "bound"),
    [
        # Issue 13's acceptance lines, presets as shipped (drag on), default gains. Without
        # the drag feed-forward these gave 30.7 mm and 103 mm; with it, 0.17 mm and 1.14 mm
        # (the Crazyflie's the same as drag-free: what is left is the jerk estimate's
        # one-period delay).
        ("crazyflie", 1.0, 5.0, 20.0, 0.005),
        ("hummingbird", 2.0, 4.0, 20.0, 0.01),
    ],
)
def test_drag_feedforward_tracks_circles_as_shipped(name, radius, period, duration, bound):
    flight = rotoropt.fly(name, rotoropt.references.circle(radius, period), duration=duration)
    assert flight.metrics().rmse < bound


def test_tilt_limit_holds_on_a_figure_eight_beyond_reach():
    """A 1.5 m figure-eight in 3 s asks for more than 35 deg. The attitude set point never
    asks for more than the combined-tilt limit (to rounding), and the flight stays within
    0.5 deg of it: the jerk feed-forward is carried through the limit and the tilt brake
    (pid/_tilt_guard.py) stops the attitude loop's overshoot. Measured peak 35.17 deg; the
    brake's model leaves out the rate integrator, which overshoots its rate limit on this
    sweep (without the brake: 36.2 deg)."""
    flight = rotoropt.fly("crazyflie", rotoropt.references.figure_eight(1.5, 3.0), duration=8.0)
    limit = default_gains(rotoropt.Model(rotoropt.load_vehicle("crazyflie")))["max_tilt"]
    att = flight.internals["attitude_ref"]
    assert np.max(np.arccos(np.cos(att[:, 0]) * np.cos(att[:, 1]))) <= limit + 1e-9
    tilt = np.arccos(np.cos(flight["phi"]) * np.cos(flight["theta"]))
    assert limit - 0.01 < np.max(tilt) < limit + math.radians(0.5)


def test_batch_rejects_mixed_rotor_inertia(models):
    """The batch flies every vehicle on the first model's equations, so the flag must agree."""
    without = rotoropt.Model(models("hummingbird").vehicle, rotor_inertia=False)
    with pytest.raises(ValueError, match="rotor inertia"):
        fly_batch([models("hummingbird"), without], hold(), duration=0.1, compiled=False)


def test_updraft_through_blade_element_rotors_is_a_simulation_error():
    """A 12 m/s updraft puts the hovering test rotors' inflow in the vortex-ring state, where
    the blade-element solve has no root: the flight stops with the condition, not CasADi's
    RuntimeError."""
    from pathlib import Path

    model = rotoropt.Model(rotoropt.load_vehicle(Path(__file__).parent / "data/bemt-quad.toml"))
    with pytest.raises(
        SimulationError, match=r"bemt-quad, flight from t = 0 s .*wind .*-12.*vortex-ring"
    ):
        fly(
            model, hold(), duration=0.1, disturbances=Disturbances(wind=(0, 0, -12)), compiled=False
        )
