"""The Monte-Carlo part of the comparison: every scenario and controller flown as a sweep.

Each sample flies the scenario on a dispersed plant (mass +-10 %, inertia +-15 %, thrust
coefficient +-5 %, uniform; the controllers keep the nominal model) in Dryden turbulence
of light or moderate intensity, with sensor noise of the Crazyflie's class, on top of the
scenario's own disturbances (gust, mass error, rotor failure). The samples come from
``rotoropt.sim.sweep`` (seeds from ``SeedSequence``; sample ``s`` is the same plant and the
same turbulence and noise seed for every controller, so the controllers are compared on
the same draws).

Turbulence: MIL-F-8785C's low-altitude model at its lowest altitude, h = 10 ft (3 m):
``sigma_w = 0.1 W20``, ``sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4``,
``L_w = h``, ``L_u = L_v = h / (0.177 + 0.000823 h)^1.2`` (h in ft), with the wind at 20 ft
``W20`` = 15 kt (light) and 30 kt (moderate). The vehicles hold or fly slowly in calm mean
air, so the frozen turbulence is carried past at an assumed 2 m/s.

Sensor noise (standard deviations): position 2 mm (a Crazyflie with Lighthouse
positioning is specified at millimetre level), velocity 1 cm/s, attitude 2 mrad (0.1
deg), rates 5 mrad/s (0.3 deg/s: the BMI088 gyro's 0.014 deg/s/sqrt(Hz) over its ~500 Hz
bandwidth).
"""

from __future__ import annotations

import dataclasses

import numpy as np

import rotoropt

from .controllers import CONTROLLERS

__all__ = [
    "DISPERSION",
    "SENSOR_NOISE",
    "WEATHER",
    "MC_METRICS",
    "monte_carlo",
    "turbulence",
]

_FT, _KNOT = 0.3048, 0.514444
_ALTITUDE_FT = 10.0
_AIRSPEED = 2.0
"""m/s that carries the frozen turbulence past a vehicle holding or flying slowly."""
_W20_KNOTS = {"light": 15.0, "moderate": 30.0}


def turbulence(level: str) -> rotoropt.disturbances.Turbulence:
    """MIL-F-8785C low-altitude Dryden turbulence at h = 10 ft, ``light`` or ``moderate``."""
    h = _ALTITUDE_FT
    sigma_w = 0.1 * _W20_KNOTS[level] * _KNOT
    sigma_u = sigma_w / (0.177 + 0.000823 * h) ** 0.4
    length_u = h / (0.177 + 0.000823 * h) ** 1.2 * _FT
    return rotoropt.disturbances.Turbulence(
        (sigma_u, sigma_u, sigma_w),
        length_scale=(length_u, length_u, h * _FT),
        airspeed=_AIRSPEED,
        heading=0.0,
    )


WEATHER = ("light", "moderate")
SENSOR_NOISE = rotoropt.disturbances.SensorNoise(
    position=2e-3, velocity=1e-2, attitude=2e-3, rates=5e-3
)
MC_METRICS = (
    "rmse",
    "steady_rmse",
    "max_error",
    "final_error",
    "settling_time",
    "overshoot",
    "energy",
    "saturated_fraction",
    "max_tilt",
)


def _sweep_api():
    from rotoropt.sim import Dispersion, SweepCase, sweep, sweep_summary

    return Dispersion, SweepCase, sweep, sweep_summary


DISPERSION = {"mass": 0.10, "inertia": 0.15, "k_thrust": 0.05}
"""Half-widths of the uniform plant dispersion: mass +-10 %, inertia +-15 %, kT +-5 %."""


def dispersion():
    """The sweep's ``Dispersion`` of :data:`DISPERSION`."""
    return _sweep_api()[0](**DISPERSION)


def _disturbances(scenario, level: str) -> rotoropt.Disturbances:
    base = scenario.disturbances or rotoropt.Disturbances()
    return dataclasses.replace(base, turbulence=turbulence(level), noise=SENSOR_NOISE)


def monte_carlo(
    chosen,
    sources: dict,
    *,
    samples: int,
    seed: int,
    scheduler,
    workers: int | None,
    duration_cap: float | None = None,
    progress: bool = False,
):
    """Fly every scenario x controller x weather as a sweep; ``(dataset, keys, summary)``.

    ``sources[(scenario, controller)]`` is the PID's :class:`GainsSource` (``None``: that
    PID is not flown). ``keys[c]`` is ``(scenario, controller, weather)`` of case ``c``;
    ``summary[c]`` the median, 5-95 % band and failure rate of every metric.
    """
    _, SweepCase, sweep, sweep_summary = _sweep_api()
    cases, keys = [], []
    for scenario in chosen:
        duration = scenario.duration
        if duration_cap is not None:
            duration = min(duration, duration_cap)
        for spec in CONTROLLERS:
            source = sources.get((scenario.name, spec.key))
            if spec.kind == "pid" and (source is None or source.origin == "tuning failed"):
                continue
            for level in WEATHER:
                labels = {"scenario": scenario.name, "controller": spec.key, "weather": level}
                cases.append(
                    SweepCase(
                        vehicle=scenario.vehicle,
                        reference=scenario.reference,
                        duration=duration,
                        controller="pid" if spec.kind == "pid" else spec.key,
                        gains=source.gains if spec.kind == "pid" else None,
                        disturbances=_disturbances(scenario, level),
                        steady_after=min(scenario.steady_after, duration),
                        labels=labels,
                    )
                )
                keys.append((scenario.name, spec.key, level))
    dataset = sweep(
        cases,
        samples=samples,
        dispersion=dispersion(),
        seed=seed,
        scheduler=scheduler,
        workers=workers,
        progress=progress,
    )
    return dataset, keys, sweep_summary(dataset)


def seeds_record(dataset) -> dict:
    """The sweep's seed, its rule and every sample's draws (for the JSON)."""
    return {
        "seed": int(dataset.attrs["seed"]),
        "rule": dataset.attrs["seed_rule"],
        "samples": [int(s) for s in dataset["sample"].values],
        "disturbance_seeds": [int(s) for s in dataset["seed"].values],
        "mass_scale": _rounded(dataset["mass_scale"].values),
        "inertia_scale": _rounded(dataset["inertia_scale"].values),
        "k_thrust_scale": _rounded(dataset["k_thrust_scale"].values),
        "retried_cases": list(dataset.attrs["retried_cases"]),
    }


def _rounded(values) -> list[float]:
    return [float(f"{v:.12g}") for v in np.asarray(values, float)]


def turbulence_description() -> dict:
    """Sigma (m/s) and length scales (m) of both levels, for the report."""
    out = {}
    for level in WEATHER:
        t = turbulence(level)
        out[level] = {
            "sigma": [round(s, 3) for s in t.sigma],
            "length_scale": [round(x, 2) for x in t.length_scale],
            "airspeed": t.airspeed,
            "w20_knots": _W20_KNOTS[level],
        }
    return out
