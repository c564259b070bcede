"""Scenarios of the tuning objective: what the tuned gains are asked to fly well.

A :class:`Scenario` starts in hover at the start of its reference and runs the common
scenario length on the nonlinear closed loop. It is a set-point step (``target``,
``yaw``) or any reference of :mod:`rotoropt.references` (``reference``, e.g. a circle
with its velocity and acceleration feed-forward), optionally with a gust, a constant
wind and a plant that differs from the controller's model (``mismatch``, applied to the
plant parameter vector only). The tracking error counts from ``track_after`` on.

The default scenarios (:func:`default_scenarios`) are a diagonal step, a vertical step with
a yaw step, a gust in a steady wind, and three scenarios of what users fly: a 1 m circle at
0.2 Hz, the same circle with a plant 20 % heavier than the controller's model, and a fast
circle beyond the tilt limit. A
set-point-only objective drives the integral gains to zero on these integrating plants
(docs/tuning.md, "Off-objective checks"); the mass error and the wind are steady loads that
only integral action removes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rotoropt.disturbances._models import Disturbances, Gust, Mismatch
from rotoropt.model._model import Model
from rotoropt.references._curves import circle, step

__all__ = ["Scenario", "default_scenarios", "dispersions", "plant_factors"]

_DRAG_NAMES = ("drag_x", "drag_y", "drag_z", "rotor_drag")


@dataclass(frozen=True)
class Scenario:
    """One scenario of the objective, with its weight.

    Without ``reference`` it is a step from hover at the origin to ``target`` and ``yaw``.
    """

    name: str
    target: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Position set point (NED, m) from hover at the origin (ignored with ``reference``)."""
    yaw: float = 0.0
    """Yaw set point (rad) from yaw 0 (ignored with ``reference``)."""
    gust: Gust | None = None
    weight: float = 1.0
    reference: object | None = None
    """Any reference with ``sample(time)`` (:mod:`rotoropt.references`); the vehicle starts
    in hover at its start point and heading, with its acceleration as the previous
    feed-forward (no jerk spike)."""
    wind: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Constant wind (NED, m/s) added to the gust."""
    mismatch: Mismatch | None = None
    """The plant differs from the controller's nominal model by these factors."""
    aero: bool = True
    """False: the vehicle flies without body and rotor drag (their parameters set to 0), in
    the plant and in the controller's model (as :func:`rotoropt.fly` flies
    ``vehicle.replace(aero=Aero())``: its drag feed-forward then sees no drag)."""
    track_after: float = 0.0
    """s: the tracking error counts from this time on (ITAE weight ``t - track_after``)."""
    scale: float | None = None
    """Position error normalisation (m); by default the step length, or 1 m."""

    def __post_init__(self) -> None:
        if not (self.weight >= 0 and math.isfinite(self.weight)):
            raise ValueError(f"Scenario {self.name!r}: weight = {self.weight!r} must be >= 0")
        if not (self.track_after >= 0 and math.isfinite(self.track_after)):
            raise ValueError(
                f"Scenario {self.name!r}: track_after = {self.track_after!r} must be >= 0 s"
            )
        if self.scale is not None and not (self.scale > 0 and math.isfinite(self.scale)):
            raise ValueError(f"Scenario {self.name!r}: scale = {self.scale!r} must be > 0 m")

    @property
    def error_scale(self) -> float:
        """Position error normalisation (m): ``scale``, else the step length, else 1 m."""
        if self.scale is not None:
            return float(self.scale)
        if self.reference is None and any(self.target):
            return max(float(np.linalg.norm(self.target)), 1.0)
        return 1.0

    @property
    def yaw_scale(self) -> float:
        return max(abs(self.yaw), 1.0) if self.yaw and self.reference is None else 1.0

    def path(self):
        """The reference flown: ``reference`` or the step to ``target`` and ``yaw``."""
        if self.reference is not None:
            return self.reference
        return step(self.target, yaw=self.yaw, start_yaw=0.0)

    def wind_at(self, time: np.ndarray) -> np.ndarray:
        """(N, 3) NED m/s at ``time`` (N,) s: constant wind plus gust."""
        wind = np.tile(np.asarray(self.wind, float), (time.size, 1))
        if self.gust is not None:
            wind = wind + self.gust.wind(time)
        return wind


# The tracking scenarios: a 1 m circle at 0.2 Hz, started at the origin (centre 1 m south),
# its rate ramped in over 1 s; the error counts after the ramp. With the preset's drag (and
# the PID's drag feed-forward) and its jerk feed-forward the PID lags by about a
# millimetre, so the error is normalised by 2 cm: a 1 mm lag costs about as much as a
# step's transient (~0.1), and a velocity D term on the measurement, which fights the
# acceleration feed-forward, does not pay. With a 20 % heavier plant the error is
# a steady load (tens of mm with the default integral gains), normalised by 0.25 m so that
# it rewards integral action without swamping the steps.
_CIRCLE = dict(radius=1.0, period=5.0, center=(-1.0, 0.0, 0.0), ramp=1.0)
_TRACK_SCALE = 0.02
_LOAD_SCALE = 0.25
# A circle beyond the tilt limit: 1 m at 2 s asks 9.9 m/s^2 sideways, 1.4 times what a
# 35 deg tilt gives (g tan 35 deg = 6.9 m/s^2). In saturation stiff outer loops make the
# vehicle swing across the path: with the tuned gains of the five-scenario objective
# (vel_p_xy at 5x its default) the Crazyflie's RMSE after the ramp was 1.43 m against
# 0.72 m with the defaults, and the held-out figure-eight at the tilt limit failed on every
# preset. The error is in metres (scale 1 m), weight 1: weight 2 brought the Crazyflie's
# figure-eight within 10 % of the defaults (551 against 509 mm) but put pos_p_xy at its
# bound and made its 2 m step settle 45 % later (docs/development.md).
_TILT_CIRCLE = dict(radius=1.0, period=2.0, center=(-1.0, 0.0, 0.0), ramp=1.0)
# Hover in a constant wind from t = 0 (through the rotor drag a steady horizontal force,
# which only the velocity integrators remove) with a (1 - cos) gust on top.
_WIND = (2.0, 2.0, 0.0)
_GUST = dict(amplitude=(2.0, 3.0, 0.0), start=0.5, duration=1.0)


def default_scenarios() -> tuple[Scenario, ...]:
    """Six scenarios (docs/tuning.md), all with the preset's own aerodynamics: a 1 m step
    north-east; a 1 m step up with a 90 deg yaw step; a gust in a steady wind; a 1 m circle
    at 0.2 Hz; the same circle with a plant 20 % heavier than the controller's model; a
    1 m circle at 0.5 Hz, beyond the tilt limit.

    The eight of the previous objective (steps north, east, up and in yaw, a gust, a steady
    wind, the two circles) flown in five: with roll = pitch and north = east tied the
    diagonal step asks both horizontal axes at once, the vertical and yaw loops barely
    couple, and the gust and the steady wind load the same loops.
    """
    path = circle(
        _CIRCLE["radius"], _CIRCLE["period"], center=_CIRCLE["center"], ramp=_CIRCLE["ramp"]
    )
    diagonal = 1.0 / math.sqrt(2.0)
    gust = Gust(_GUST["amplitude"], start=_GUST["start"], duration=_GUST["duration"])
    return (
        Scenario("step north-east", target=(diagonal, diagonal, 0.0)),
        Scenario("step up and yaw", target=(0.0, 0.0, -1.0), yaw=math.pi / 2),
        Scenario("gust in steady wind", gust=gust, wind=_WIND, scale=_LOAD_SCALE),
        Scenario("circle", reference=path, track_after=_CIRCLE["ramp"], scale=_TRACK_SCALE),
        Scenario(
            "circle, mass +20 %",
            reference=path,
            mismatch=Mismatch(mass_scale=1.2),
            track_after=_CIRCLE["ramp"],
            scale=_LOAD_SCALE,
        ),
        Scenario(
            "circle at the tilt limit",
            reference=circle(
                _TILT_CIRCLE["radius"],
                _TILT_CIRCLE["period"],
                center=_TILT_CIRCLE["center"],
                ramp=_TILT_CIRCLE["ramp"],
            ),
            track_after=_TILT_CIRCLE["ramp"],
            scale=1.0,
        ),
    )


def plant_factors(model: Model, scenario: Scenario) -> np.ndarray:
    """(n_p,) factors by which ``scenario`` scales the plant parameter vector (1: unchanged):
    its mismatch, and zero drag without ``aero``."""
    layout = model.parameters
    nominal = np.asarray(layout.values, float)
    factors = np.ones(nominal.size)
    if scenario.mismatch is not None:
        sample = Disturbances(mismatch=scenario.mismatch).sample(np.zeros(1), layout)
        safe = np.where(nominal != 0, nominal, 1.0)
        factors = np.where(nominal != 0, sample.parameters[0] / safe, 1.0)
    return factors * controller_factors(model, scenario)


def controller_factors(model: Model, scenario: Scenario) -> np.ndarray:
    """(n_p,) factors on the controller's model parameters: zero drag without ``aero``
    (a mismatch changes the plant only)."""
    layout = model.parameters
    factors = np.ones(len(layout.names))
    if not scenario.aero:
        for name in _DRAG_NAMES:
            if name in layout.names:
                factors[layout.index(name)] = 0.0
    return factors


def dispersions(model: Model) -> np.ndarray:
    """Plant parameter vectors (n_p, 4): nominal; mass and inertia +20 %; -20 %; kT -10 %."""
    layout = model.parameters
    t = np.zeros(1)
    cases = (
        Mismatch(),
        Mismatch(mass_scale=1.2, inertia_scale=1.2),
        Mismatch(mass_scale=0.8, inertia_scale=0.8),
        Mismatch(k_thrust_scale=0.9),
    )
    return np.column_stack(
        [Disturbances(mismatch=m).sample(t, layout).parameters[0] for m in cases]
    )
