"""What a sweep flies: cases (vehicle, reference, controller, gains, disturbances, duration),
a plant dispersion, and the random draws of every sample.

Everything here is a small picklable description: vehicles are :class:`~rotoropt.Vehicle`
dataclasses (or preset names), controllers are names or picklable factories, never CasADi
objects. Workers turn them into Models and compiled Functions themselves.

Seeds. Sample ``s`` of every case draws from ``SeedSequence(seed).spawn(...)[s]``, built
directly as ``SeedSequence(seed, spawn_key=(s,))``: a sample's draws depend only on the
sweep's seed and the sample's index, not on the case, the chunking, the worker or which
other samples run. Every case sees the same draws for sample ``s`` (common random numbers),
so differences between controllers are not blurred by different vehicles or weather.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from rotoropt.disturbances._models import Disturbances, Mismatch

__all__ = ["SweepCase", "Dispersion", "sweep_grid", "sample_draws", "PYTHON_CONTROLLERS"]

PYTHON_CONTROLLERS = ("lmpc", "nmpc")
"""Controller names a worker builds itself: :class:`~rotoropt.LinearMpc` and
:class:`~rotoropt.NonlinearMpc` with their defaults."""


@dataclass(frozen=True)
class Dispersion:
    """Uniform relative dispersion of the plant about the controller's nominal vehicle.

    Each sample draws ``scale = 1 + half_width * U(-1, 1)`` per field, applied as a
    :class:`~rotoropt.Mismatch` (on top of any mismatch the case's disturbances carry):
    the controller keeps the nominal values.
    """

    mass: float = 0.0
    """Half-width as a fraction (0.1: mass within +-10 %)."""
    inertia: float = 0.0
    """Half-width; one factor scales all six inertia entries."""
    k_thrust: float = 0.0
    """Half-width; one factor scales every rotor's thrust coefficient."""

    def __post_init__(self) -> None:
        for name in ("mass", "inertia", "k_thrust"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float | np.floating):
                raise ValueError(f"Dispersion.{name} = {value!r}: must be a number in [0, 1)")
            if not (math.isfinite(value) and 0.0 <= value < 1.0):
                raise ValueError(f"Dispersion.{name} = {value!r}: must be in [0, 1)")
            object.__setattr__(self, name, float(value))

    @property
    def half_widths(self) -> np.ndarray:
        """(3,) mass, inertia, k_thrust half-widths."""
        return np.array([self.mass, self.inertia, self.k_thrust])


@dataclass(frozen=True)
class SweepCase:
    """One point of a sweep, flown once per sample.

    ``labels`` become coordinates along the ``case`` dimension of the result (the
    swept parameters); :func:`sweep_grid` fills them in.
    """

    vehicle: object
    """A :class:`~rotoropt.Vehicle` or a preset name (the controller's nominal vehicle)."""
    reference: object
    """A ``rotoropt.references`` reference."""
    duration: float
    """s."""
    controller: str | Callable = "pid"
    """``"pid"`` (the built-in PID, flown in compiled batches), ``"lmpc"``, ``"nmpc"``, or a
    picklable factory ``model -> Controller`` (flown one flight at a time)."""
    gains: object = None
    """:class:`~rotoropt.PidGains` of the PID (``default_gains`` when ``None``)."""
    disturbances: Disturbances | None = None
    """The template; each sample replaces its seed and multiplies its mismatch."""
    steady_after: float = 0.0
    """s: ``steady_rmse`` uses the samples from this time on."""
    labels: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (
            isinstance(self.duration, int | float | np.floating)
            and not isinstance(self.duration, bool)
            and math.isfinite(self.duration)
            and self.duration > 0
        ):
            raise ValueError(
                f"SweepCase.duration = {self.duration!r}: must be a positive time in s"
            )
        object.__setattr__(self, "duration", float(self.duration))
        if isinstance(self.controller, str):
            if self.controller not in ("pid", *PYTHON_CONTROLLERS):
                raise ValueError(
                    f"SweepCase.controller = {self.controller!r}: use 'pid', 'lmpc', 'nmpc' or a "
                    "picklable factory model -> Controller"
                )
        elif not callable(self.controller):
            raise ValueError(f"SweepCase.controller = {self.controller!r}: not a name or callable")
        if self.disturbances is not None and not isinstance(self.disturbances, Disturbances):
            raise ValueError(
                f"SweepCase.disturbances = {self.disturbances!r}: expected Disturbances"
            )
        if not callable(getattr(self.reference, "sample", None)):
            raise ValueError(f"SweepCase.reference = {self.reference!r}: expected a reference")
        object.__setattr__(self, "labels", dict(self.labels))

    @property
    def batched(self) -> bool:
        """True when the flights run as one compiled batch (the built-in PID)."""
        return isinstance(self.controller, str) and self.controller == "pid"

    def disturbances_for(self, scales: np.ndarray, seed: int) -> Disturbances:
        """The template with the sample's ``seed`` and its (3,) mismatch ``scales``."""
        base = self.disturbances or Disturbances()
        m = base.mismatch or Mismatch()
        mismatch = Mismatch(
            mass_scale=m.mass_scale * float(scales[0]),
            inertia_scale=m.inertia_scale * float(scales[1]),
            k_thrust_scale=m.k_thrust_scale * float(scales[2]),
        )
        return replace(base, seed=int(seed), mismatch=mismatch)


def _label(key: str, value: object) -> object:
    if isinstance(value, int | float | str) and not isinstance(value, bool):
        return value
    name = getattr(value, "name", None) if key == "vehicle" else None
    if isinstance(name, str):
        return name
    raise ValueError(
        f"sweep_grid: give the {key}s as a dict label -> value (a {type(value).__name__} has no "
        "label of its own)"
    )


def _axis(key: str, values) -> list[tuple[object, object]]:
    if isinstance(values, Mapping):
        items = list(values.items())
    elif isinstance(values, str) or not isinstance(values, Sequence):
        items = [(_label(key, values), values)]
    else:
        items = [(_label(key, v), v) for v in values]
    if not items:
        raise ValueError(f"sweep_grid: {key}s is empty")
    return items


def sweep_grid(
    *,
    vehicles,
    references,
    durations,
    controllers=("pid",),
    gains=None,
    disturbances=None,
    steady_after: float = 0.0,
) -> list[SweepCase]:
    """Every combination (Cartesian product) of the given axes, as :class:`SweepCase` objects.

    Each axis is one value, a list, or a dict ``label -> value`` (labels are the
    coordinates of the result; preset names, controller names and durations label
    themselves). Axes: ``vehicle``, ``reference``, ``duration``, ``controller``,
    ``gains`` (``{"default": None}`` unless given) and ``disturbance``
    (``{"calm": None}`` unless given).
    """
    axes = {
        "vehicle": _axis("vehicle", vehicles),
        "reference": _axis("reference", references),
        "duration": _axis("duration", durations),
        "controller": _axis("controller", controllers),
        "gains": _axis("gains", {"default": None} if gains is None else gains),
        "disturbance": _axis(
            "disturbance", {"calm": None} if disturbances is None else disturbances
        ),
    }
    cases = []
    for combo in itertools.product(*axes.values()):
        labels = {key: label for key, (label, _) in zip(axes, combo, strict=True)}
        v = {key: value for key, (_, value) in zip(axes, combo, strict=True)}
        cases.append(
            SweepCase(
                vehicle=v["vehicle"],
                reference=v["reference"],
                duration=v["duration"],
                controller=v["controller"],
                gains=v["gains"],
                disturbances=v["disturbance"],
                steady_after=steady_after,
                labels=labels,
            )
        )
    return cases


def sample_draws(
    seed: int, samples: Sequence[int], dispersion: Dispersion
) -> tuple[np.ndarray, np.ndarray]:
    """Mismatch scales (k, 3) (mass, inertia, k_thrust) and disturbance seeds (k,) uint64
    of the sample indices ``samples``, from ``SeedSequence(seed, spawn_key=(s,))``.

    Each sample's sequence spawns two: the first draws the dispersion (three uniforms),
    the second gives the :class:`~rotoropt.Disturbances` seed (turbulence and noise).
    """
    scales = np.ones((len(samples), 3))
    seeds = np.zeros(len(samples), dtype=np.uint64)
    half = dispersion.half_widths
    for k, s in enumerate(samples):
        plant, weather = np.random.SeedSequence(seed, spawn_key=(int(s),)).spawn(2)
        scales[k] = 1.0 + half * np.random.default_rng(plant).uniform(-1.0, 1.0, 3)
        seeds[k] = weather.generate_state(1, np.uint64)[0]
    return scales, seeds
