"""The flights of the comparison: vehicle, reference, disturbances and duration.

Every scenario starts in hover at the reference's start point (``fly``'s default),
with motor dynamics and 1 kHz physics (Heun). Every vehicle is its preset as shipped,
aerodynamics included: the Crazyflie keeps its rotor drag (rotorpy's ``k_d``) on the
acceptance circle too, as users fly it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import rotoropt

__all__ = ["Scenario", "scenarios", "SCENARIO_NAMES"]

# Acceleration of a 1 m circle flown in 2.6 s: r (2 pi / T)^2 = 5.84 m/s^2, a tilt of
# atan(5.84 / 9.81) = 30.8 deg, just inside the 35 deg limit of the PID and the MPCs.
_FAST_PERIOD = 2.6
# Figure-eight of 1 m half-extent in 2.4 s: peak lateral acceleration 2 size (2 pi /
# T)^2 = 13.7 m/s^2, about twice what the 35 deg tilt limit allows: the controllers
# must cut corners and the rotors hit their limits on the turns.
_EIGHT_SIZE, _EIGHT_PERIOD = 1.0, 2.4


@dataclass(frozen=True)
class Scenario:
    """One flight of the comparison, flown by every controller."""

    name: str
    """Short key (file names, JSON)."""
    title: str
    """One-line description for the report."""
    vehicle: rotoropt.Vehicle
    reference: object
    """A ``rotoropt.references`` reference."""
    duration: float
    """s."""
    disturbances: rotoropt.Disturbances | None = None
    steady_after: float = 0.0
    """s: the steady-state RMSE column uses the samples after this time."""
    note: str = ""
    """What the scenario does to the vehicle, for the report."""

    @property
    def preset(self) -> str:
        """The preset the vehicle comes from (gains files are named after it)."""
        return self.vehicle.name


def _crazyflie() -> rotoropt.Vehicle:
    return rotoropt.load_vehicle("crazyflie")


def scenarios(*, full: bool = False) -> list[Scenario]:
    """The scenarios: all eight with full durations, or a short subset (``full=False``).

    The short setting keeps the step, the acceptance circle and the rotor failure,
    with shorter flights, so that it runs in well under a minute.
    """
    cf = _crazyflie()
    hexa = rotoropt.load_vehicle("hexacopter")
    center = (0.0, 0.0, -1.0)
    gust = rotoropt.disturbances.Gust((5.0, 0.0, 0.0), start=1.0, duration=2.0)
    out = [
        Scenario(
            "step",
            "2 m step north (Crazyflie, preset rotor drag)",
            cf,
            rotoropt.references.step((2.0, 0.0, -1.0), start=center),
            6.0 if full else 4.0,
            steady_after=3.0,
            note="ideal step at t = 0; settling into a 2 % band (4 cm)",
        ),
        Scenario(
            "step_hummingbird",
            "2 m step north (hummingbird, preset body and rotor drag)",
            rotoropt.load_vehicle("hummingbird"),
            rotoropt.references.step((2.0, 0.0, -1.0), start=center),
            6.0,
            steady_after=3.0,
            note="the same step on the 0.5 kg hummingbird preset, for comparison with the "
            "Crazyflie",
        ),
        Scenario(
            "circle",
            "circle r = 1 m at 0.2 Hz (Crazyflie as shipped, rotor drag)",
            cf,
            rotoropt.references.circle(1.0, 5.0, center=center),
            15.0 if full else 7.0,
            steady_after=5.0,
            note="the acceptance case, the preset as shipped (rotor drag on); the rate ramps "
            "in over the first period (5 s)",
        ),
        Scenario(
            "fast_circle",
            f"circle r = 1 m in {_FAST_PERIOD} s, tilt ~31 deg (Crazyflie, rotor drag)",
            cf,
            rotoropt.references.circle(1.0, _FAST_PERIOD, center=center),
            4 * _FAST_PERIOD,
            steady_after=_FAST_PERIOD,
            note=f"centripetal acceleration {1.0 * (2 * math.pi / _FAST_PERIOD) ** 2:.2f} m/s^2, "
            "near the 35 deg tilt limit",
        ),
        Scenario(
            "figure_eight",
            f"figure-eight {2 * _EIGHT_SIZE:g} m x {_EIGHT_SIZE:g} m in {_EIGHT_PERIOD} s "
            "(Crazyflie, rotor drag)",
            cf,
            rotoropt.references.figure_eight(_EIGHT_SIZE, _EIGHT_PERIOD, center=center),
            4 * _EIGHT_PERIOD,
            steady_after=_EIGHT_PERIOD,
            note="asks for up to "
            f"{2 * _EIGHT_SIZE * (2 * math.pi / _EIGHT_PERIOD) ** 2:.1f} m/s^2 sideways, twice "
            "what the tilt limit allows: rotor and tilt saturation",
        ),
        Scenario(
            "gust",
            "5 m/s (1 - cos) gust from the south while hovering (Crazyflie, rotor drag)",
            cf,
            rotoropt.references.hold(center),
            6.0,
            disturbances=rotoropt.Disturbances(gust=gust),
            steady_after=4.0,
            note="gust north, peak 5 m/s at t = 2 s, from t = 1 s to 3 s; it acts through "
            "the rotor H-force",
        ),
        Scenario(
            "mass_error",
            "circle r = 1 m at 0.2 Hz with the plant 20 % heavier (Crazyflie, rotor drag)",
            cf,
            rotoropt.references.circle(1.0, 5.0, center=center),
            15.0,
            disturbances=rotoropt.Disturbances(
                mismatch=rotoropt.disturbances.Mismatch(mass_scale=1.2)
            ),
            steady_after=5.0,
            note="`Mismatch(mass_scale=1.2)`: every controller keeps the nominal mass",
        ),
        Scenario(
            "rotor_failure",
            "hexacopter (PNPNPN) holding position, rotor 1 fails at t = 1 s",
            hexa,
            rotoropt.references.hold(center),
            6.0 if full else 3.0,
            disturbances=rotoropt.Disturbances(
                faults=(rotoropt.disturbances.RotorFault(0, at=1.0),)
            ),
            steady_after=1.0,
            note="rotor 1 (0-based index 0) gives no thrust from t = 1 s; every controller "
            "gets the rotor health from fly (the PID's allocation, the MPCs' pinned input)",
        ),
    ]
    if full:
        return out
    return [s for s in out if s.name in ("step", "circle", "rotor_failure")]


SCENARIO_NAMES = tuple(s.name for s in scenarios(full=True))
"""Keys of every scenario of the full setting, in order."""
