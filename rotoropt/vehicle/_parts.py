"""Vehicle description: immutable dataclasses in SI units, radians inside.

A :class:`Vehicle` is plain data. It checks itself on construction
(:func:`check_vehicle`) so that no invalid airframe reaches the model, whether it
came from a TOML file (see :mod:`rotoropt.vehicle._file`) or was built in code.
Checks that need geometry evaluate the same CasADi expressions the model uses
(:mod:`rotoropt.physics._rotor_geometry`), never a second copy of them.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from rotoropt.errors import VehicleError
from rotoropt.physics._blade_geometry import BladeGeometry
from rotoropt.physics._inflow import DEFAULT_AIR_DENSITY
from rotoropt.physics._rotor_geometry import allocation_matrix, rotor_position

__all__ = ["Aero", "BladeGeometry", "Motor", "Propeller", "Rotor", "Vehicle"]


@dataclass(frozen=True)
class Propeller:
    """Propeller coefficients: ``T = k_thrust Omega^2``; ``Q = k_torque Omega^2`` in hover.

    With a ``diameter``, a quadratic propeller's torque outside hover follows momentum theory
    (``docs/model.md``, section 5a); without one it stays ``k_torque Omega^2`` everywhere.
    """

    k_thrust: float
    """Thrust coefficient (N/(rad/s)^2)."""
    k_torque: float
    """Torque (drag moment) coefficient in hover (N m/(rad/s)^2)."""
    model: Literal["quadratic", "bemt"] = "quadratic"
    """``"quadratic"`` (``k_thrust Omega^2``) or ``"bemt"`` (blade element/momentum)."""
    geometry: BladeGeometry | None = None
    """Blade geometry; required for ``model == "bemt"``."""
    diameter: float | None = None
    """Rotor diameter (m); ``None``: no momentum-theory torque (quadratic propellers)."""
    air_density: float = DEFAULT_AIR_DENSITY
    """Air density (kg/m^3) for the momentum-theory torque."""

    @property
    def momentum(self) -> bool:
        """Whether the torque follows momentum theory outside hover (quadratic, with a diameter)."""
        return self.model == "quadratic" and self.diameter is not None


@dataclass(frozen=True)
class Motor:
    """Brushless DC motor: ``i = (v - k_e Omega)/R``, ``tau = k_tau i``."""

    k_e: float
    """Back-EMF constant (V s/rad)."""
    resistance: float
    """Winding resistance (ohm)."""
    rotor_inertia: float
    """Moment of inertia of motor and propeller about the shaft (kg m^2)."""
    v_max: float
    """Supply voltage, the largest applicable voltage (V)."""
    k_df: float = 0.0
    """Dynamic (viscous) friction (N m s/rad)."""
    k_tau: float | None = None
    """Torque constant (N m/A); ``None`` means ``k_e`` (ideal square-wave BLDC)."""

    @property
    def torque_constant(self) -> float:
        """The torque constant in use (N m/A): ``k_tau`` if given, else ``k_e``."""
        return self.k_e if self.k_tau is None else self.k_tau


@dataclass(frozen=True)
class Rotor:
    """One rotor: where it is, which way it turns, its propeller and motor."""

    arm: float
    """Distance from the centre of mass in the b1-b2 plane (m)."""
    angle: float
    """Arm angle from b1 towards b2, clockwise seen from above (rad)."""
    spin: Literal[1, -1]
    """+1 clockwise seen from above (angular velocity along +b3), -1 counter-clockwise."""
    propeller: Propeller
    motor: Motor
    height: float = 0.0
    """Height of the rotor disc above the centre of mass (m)."""

    @property
    def position(self) -> np.ndarray:
        """Rotor position in body axes (m), shape (3,)."""
        return np.asarray(rotor_position(self.arm, self.angle, self.height), dtype=float).ravel()


@dataclass(frozen=True)
class Aero:
    """Aerodynamic effects beyond rotor thrust; all zero (off) by default."""

    drag: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Body drag coefficients ``c_x, c_y, c_z`` (N/(m/s)^2): ``D = -|v_air| diag(c) v_air``."""
    rotor_drag: float = 0.0
    """Rotor H-force coefficient ``k_h`` (N s/m per rad/s): ``H = -Omega k_h v_air_horizontal``."""


@dataclass(frozen=True)
class Vehicle:
    """A multicopter airframe, in SI units with angles in radians.

    Build it directly or with :func:`rotoropt.load_vehicle`. Construction checks
    the data and raises :class:`~rotoropt.errors.VehicleError` naming the problem.
    """

    name: str
    mass: float
    """Total mass (kg)."""
    inertia: tuple[tuple[float, float, float], ...]
    """Inertia tensor about the centre of mass in body axes (kg m^2), 3 x 3 nested tuple."""
    rotors: tuple[Rotor, ...]
    gravity: float = 9.81
    """Gravitational acceleration (m/s^2)."""
    aero: Aero = field(default_factory=Aero)
    source: str = "<code>"
    """Where the description came from (a file path or ``preset:NAME``), for messages."""
    citation: str = ""
    """Where the numbers come from (the file's ``source`` key)."""
    description: str = ""

    def __post_init__(self) -> None:
        check_vehicle(self)

    @property
    def n_rotors(self) -> int:
        """Number of rotors."""
        return len(self.rotors)

    @property
    def inertia_matrix(self) -> np.ndarray:
        """The inertia tensor as a fresh (3, 3) array (kg m^2)."""
        return np.array(self.inertia, dtype=float)

    @property
    def weight(self) -> float:
        """Weight ``m g`` (N)."""
        return self.mass * self.gravity

    def replace(self, **changes: object) -> Vehicle:
        """Return a copy with some fields changed (and checked again)."""
        return dataclasses.replace(self, **changes)


def _fail(vehicle: Vehicle, key: str, value: object, problem: str) -> VehicleError:
    return VehicleError(f"{vehicle.source}: {key} = {value!r}: {problem}")


def _check_positive(vehicle: Vehicle, key: str, value: float, *, allow_zero: bool = False) -> None:
    ok = value >= 0 if allow_zero else value > 0
    if not (np.isfinite(value) and ok):
        wanted = "non-negative" if allow_zero else "positive"
        raise _fail(vehicle, key, value, f"must be a finite {wanted} number")


def check_vehicle(vehicle: Vehicle) -> None:
    """Check a vehicle's physical consistency; raise :class:`VehicleError` on the first problem."""
    _check_positive(vehicle, "mass", vehicle.mass)
    _check_positive(vehicle, "gravity", vehicle.gravity)
    _check_inertia(vehicle)
    if len(vehicle.rotors) < 4:
        raise _fail(
            vehicle, "rotors", f"{len(vehicle.rotors)} rotors", "a multicopter needs at least 4"
        )
    for i, rotor in enumerate(vehicle.rotors):
        _check_rotor(vehicle, i, rotor)
    _check_aero(vehicle)
    _check_rotor_places(vehicle)
    _check_allocation_rank(vehicle)


def _check_inertia(vehicle: Vehicle) -> None:
    inertia = np.asarray(vehicle.inertia, dtype=float)
    if inertia.shape != (3, 3) or not np.all(np.isfinite(inertia)):
        raise _fail(vehicle, "inertia", vehicle.inertia, "must be a finite 3 x 3 matrix")
    scale = np.max(np.abs(inertia))
    if not np.allclose(inertia, inertia.T, rtol=0, atol=1e-9 * scale):
        raise _fail(vehicle, "inertia", vehicle.inertia, "must be symmetric")
    moments = np.linalg.eigvalsh(inertia)
    if moments[0] <= 0:
        raise _fail(
            vehicle,
            "inertia",
            vehicle.inertia,
            f"must be positive definite; its principal moments are {moments.tolist()}",
        )
    # A real mass distribution has I1 + I2 >= I3 for every ordering of the principal
    # moments; only the largest moment can violate it. The tolerance allows a flat plate.
    if moments[0] + moments[1] < moments[2] * (1 - 1e-9):
        raise _fail(
            vehicle,
            "inertia",
            vehicle.inertia,
            f"principal moments {moments.tolist()} violate the triangle inequality "
            f"{moments[0]:.4g} + {moments[1]:.4g} < {moments[2]:.4g}; no rigid body has them",
        )


def _check_rotor(vehicle: Vehicle, i: int, rotor: Rotor) -> None:
    where = f"rotors[{i}]"
    _check_positive(vehicle, f"{where}.arm", rotor.arm)
    if not np.isfinite(rotor.angle):
        raise _fail(vehicle, f"{where}.angle", rotor.angle, "must be finite")
    if not np.isfinite(rotor.height):
        raise _fail(vehicle, f"{where}.height", rotor.height, "must be finite")
    if rotor.spin not in (1, -1):
        raise _fail(vehicle, f"{where}.spin", rotor.spin, "must be +1 (cw) or -1 (ccw)")
    prop = rotor.propeller
    _check_positive(vehicle, f"{where}.propeller.k_thrust", prop.k_thrust)
    _check_positive(vehicle, f"{where}.propeller.k_torque", prop.k_torque)
    if prop.model not in ("quadratic", "bemt"):
        raise _fail(
            vehicle, f"{where}.propeller.model", prop.model, 'must be "quadratic" or "bemt"'
        )
    if prop.model == "bemt":
        _check_geometry(vehicle, f"{where}.propeller", prop.geometry)
    if prop.diameter is not None:
        _check_positive(vehicle, f"{where}.propeller.diameter", prop.diameter)
    _check_positive(vehicle, f"{where}.propeller.air_density", prop.air_density)
    motor = rotor.motor
    _check_positive(vehicle, f"{where}.motor.k_e", motor.k_e)
    _check_positive(vehicle, f"{where}.motor.k_tau", motor.torque_constant)
    _check_positive(vehicle, f"{where}.motor.resistance", motor.resistance)
    _check_positive(vehicle, f"{where}.motor.rotor_inertia", motor.rotor_inertia)
    _check_positive(vehicle, f"{where}.motor.v_max", motor.v_max)
    _check_positive(vehicle, f"{where}.motor.k_df", motor.k_df, allow_zero=True)


def _check_geometry(vehicle: Vehicle, where: str, geometry: BladeGeometry | None) -> None:
    if geometry is None:
        raise _fail(
            vehicle, f"{where}.model", "bemt", "needs blade geometry (diameter, chord, blades, ...)"
        )
    for name in ("diameter", "chord", "lift_slope", "air_density"):
        _check_positive(vehicle, f"{where}.{name}", getattr(geometry, name))
    _check_positive(
        vehicle, f"{where}.drag_coefficient", geometry.drag_coefficient, allow_zero=True
    )
    if not isinstance(geometry.tip_loss, bool):
        raise _fail(vehicle, f"{where}.tip_loss", geometry.tip_loss, "must be true or false")
    if geometry.blades < 1:
        raise _fail(vehicle, f"{where}.blades", geometry.blades, "must be at least 1")
    if not 0 <= geometry.root_cutout < 1:
        raise _fail(vehicle, f"{where}.root_cutout", geometry.root_cutout, "must be in [0, 1)")
    if (geometry.pitch is None) == (geometry.theta_75 is None):
        raise _fail(
            vehicle,
            f"{where}.pitch",
            geometry.pitch,
            "give exactly one of `pitch` (m) or `theta_75` (deg, with optional `twist`)",
        )
    if geometry.pitch is not None:
        _check_positive(vehicle, f"{where}.pitch", geometry.pitch)


def _check_aero(vehicle: Vehicle) -> None:
    drag = vehicle.aero.drag
    if len(drag) != 3:
        raise _fail(vehicle, "aero.drag", drag, "must have three entries [c_x, c_y, c_z]")
    for axis, c in zip("xyz", drag, strict=True):
        _check_positive(vehicle, f"aero.drag (c_{axis})", c, allow_zero=True)
    _check_positive(vehicle, "aero.rotor_drag", vehicle.aero.rotor_drag, allow_zero=True)


def _check_rotor_places(vehicle: Vehicle) -> None:
    positions = [rotor.position for rotor in vehicle.rotors]
    for i in range(len(positions)):
        for j in range(i):
            # Two rotor hubs closer than a millimetre are a copy-paste slip, not a design.
            if np.linalg.norm(positions[i] - positions[j]) < 1e-3:
                raise _fail(
                    vehicle,
                    f"rotors[{i}]",
                    f"at {np.round(positions[i], 4).tolist()} m",
                    f"is at the same place as rotors[{j}]",
                )


_WRENCH_AXES = ("thrust T_total", "roll moment M_x", "pitch moment M_y", "yaw moment M_z")


def static_allocation(vehicle: Vehicle) -> np.ndarray:
    """The allocation matrix (4, n) from the vehicle file's static coefficients (before
    any Model is built: the checks and plausibility warnings of a Vehicle use it)."""
    rotors = vehicle.rotors
    return np.asarray(
        allocation_matrix(
            [r.position for r in rotors],
            [r.propeller.k_thrust for r in rotors],
            [r.propeller.k_torque for r in rotors],
            [r.spin for r in rotors],
        ),
        dtype=float,
    )


def _check_allocation_rank(vehicle: Vehicle) -> None:
    rotors = vehicle.rotors
    matrix = static_allocation(vehicle)
    norms = np.linalg.norm(matrix, axis=1)
    hint = " (all rotors spin the same way)" if len({r.spin for r in rotors}) == 1 else ""
    # A row at rounding level of the largest (e.g. sin(pi) ~ 1e-16 for rotors on one axis) is zero.
    if np.any(norms <= 1e-12 * norms.max()):
        axis = _WRENCH_AXES[int(np.argmin(norms))]
        raise _fail(vehicle, "rotors", f"{len(rotors)} rotors", f"no rotor produces any {axis}")
    # Scale each row to unit size so that the rank test compares like with like
    # (thrust rows are ~1e3 times the yaw row for real propellers).
    u, s, _ = np.linalg.svd(matrix / norms[:, None])
    if s[-1] > 1e-9 * s[0]:
        return
    rank = int(np.sum(s > 1e-9 * s[0]))
    blind = np.abs(u[:, -1])
    # The blind direction mixes axes (e.g. thrust and yaw when all spins agree); name the
    # last axis that takes a large share of it, since thrust is the one users keep.
    axis = _WRENCH_AXES[max(i for i in range(4) if blind[i] >= 0.5 * blind.max())]
    raise _fail(
        vehicle,
        "rotors",
        f"{len(rotors)} rotors",
        f"the allocation matrix has rank {rank} < 4: the {axis} cannot be controlled{hint}",
    )
