"""What a trim is for and what it gives: :class:`FlightCondition` and :class:`Trim`.

Plain data (SI units, radians); the solver is :mod:`rotoropt.analysis._trim`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rotoropt.errors import TrimError

__all__ = ["FlightCondition", "Trim"]


@dataclass(frozen=True)
class FlightCondition:
    """A steady flight condition. Speeds in m/s, angles in rad, NED axes."""

    yaw: float = 0.0
    """Body yaw ``psi`` (rad)."""
    climb: float = 0.0
    """Climb rate, up positive (m/s); ``z_dot = -climb``."""
    forward: float = 0.0
    """Horizontal ground speed along ``heading`` (m/s); equals the airspeed without wind."""
    heading: float = 0.0
    """Direction of the ground track from north towards east (rad)."""
    turn_radius: float | None = None
    """Radius of a coordinated turn (m): positive turns right (clockwise seen from above)."""
    wind: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Wind velocity, NED (m/s): the velocity of the air over the ground."""

    @property
    def ground_velocity(self) -> np.ndarray:
        """Velocity over the ground (3,), NED, m/s."""
        return np.array(
            [
                self.forward * math.cos(self.heading),
                self.forward * math.sin(self.heading),
                -self.climb,
            ]
        )

    @property
    def yaw_rate(self) -> float:
        """``psi_dot`` (rad/s): ``forward / turn_radius`` in a turn, else 0."""
        return 0.0 if self.turn_radius is None else self.forward / self.turn_radius

    @property
    def kind(self) -> str:
        """``"hover"``, ``"climb"`` (vertical), ``"forward"`` or ``"turn"``."""
        if self.turn_radius is not None:
            return "turn"
        if self.forward != 0:
            return "forward"
        return "climb" if self.climb != 0 else "hover"

    def describe(self) -> str:
        """A short description with units (degrees for angles), for messages and reports."""
        parts = [self.kind]
        if self.forward:
            parts.append(f"at {self.forward:g} m/s heading {math.degrees(self.heading):g} deg")
        if self.climb:
            parts.append(f"climbing at {self.climb:g} m/s")
        if self.turn_radius is not None:
            parts.append(f"radius {self.turn_radius:g} m")
        parts.append(f"yaw {math.degrees(self.yaw):g} deg")
        if any(self.wind):
            parts.append(f"wind {list(self.wind)} m/s NED")
        return ", ".join(parts)

    def parameter_vector(self) -> np.ndarray:
        """``[psi, V_n (3), psi_dot, wind (3)]``: the parameter of the trim problems."""
        return np.concatenate(
            [[self.yaw], self.ground_velocity, [self.yaw_rate], np.asarray(self.wind, float)]
        )

    def check(self) -> None:
        """Raise :class:`TrimError` for a condition that is not steady or not finite."""
        values = [self.yaw, self.climb, self.forward, self.heading, *self.wind]
        if self.turn_radius is not None:
            values.append(self.turn_radius)
        if not all(math.isfinite(v) for v in values):
            raise TrimError(f"flight condition {self.describe()}: every number must be finite")
        if len(self.wind) != 3:
            raise TrimError(f"wind = {self.wind!r}: must have three NED components (m/s)")
        if self.turn_radius is not None:
            if self.turn_radius == 0:
                raise TrimError("turn_radius = 0 m: a turn needs a non-zero radius")
            if self.forward <= 0:
                raise TrimError(
                    f"a turn of radius {self.turn_radius:g} m needs a positive forward speed; "
                    f"got forward = {self.forward:g} m/s"
                )
            if any(self.wind):
                raise TrimError(
                    f"wind = {list(self.wind)} m/s: a turn at constant ground speed in wind is "
                    "not a steady state (the airspeed changes round the circle)"
                )


@dataclass(frozen=True, eq=False)
class Trim:
    """A trimmed operating point (result of :func:`trim`). SI units, angles in rad."""

    state: np.ndarray
    """The 12 rigid-body states (CONVENTIONS.md order); position at the origin."""
    rotor_speed: np.ndarray
    """Rotor speeds (n,), rad/s."""
    voltage: np.ndarray
    """Steady motor voltages (n,), V."""
    current: np.ndarray
    """Motor currents (n,), A."""
    thrust: np.ndarray
    """Per-rotor thrust (n,), N."""
    power: float
    """Total electrical power ``sum v_i i_i`` (W)."""
    residual: float
    """``|x_dot - x_dot_prescribed|`` at the trim (m/s^2, rad/s^2 mixed; 0 is exact)."""
    active_limits: tuple[str, ...]
    """Limits the trim sits on, e.g. ``("v_3 = v_max",)``; empty when none."""
    condition: FlightCondition
    state_rate: np.ndarray
    """The prescribed ``x_dot`` (12,): ground velocity and the yaw rate of a turn."""
    iterations: int
    """Newton or IPOPT iterations of the final solve."""
    wall_time: float
    """Seconds spent in :meth:`Trimmer.solve`."""
    solver: str
    """``"newton"`` (four rotors) or ``"ipopt"`` (minimum power)."""
    names: tuple[str, ...] = field(default=(), repr=False)

    @property
    def x_motors(self) -> np.ndarray:
        """The state with motor dynamics (12 + n,): ``state`` then ``rotor_speed``."""
        return np.concatenate([self.state, self.rotor_speed])

    @property
    def wind(self) -> np.ndarray:
        """Wind velocity (3,), NED, m/s."""
        return np.asarray(self.condition.wind, dtype=float)

    @property
    def roll(self) -> float:
        return float(self.state[6])

    @property
    def pitch(self) -> float:
        return float(self.state[7])

    @property
    def total_thrust(self) -> float:
        return float(np.sum(self.thrust))

    def to_dict(self) -> dict:
        """JSON-ready dict: ``state``, ``rotor_speed``, ``voltage``, ``current``, ``thrust``,
        ``power`` and the rest (SI units, radians)."""
        c = self.condition
        return {
            "vehicle": self.names[0] if self.names else "",
            "state_names": list(self.names[1:]),
            "state": self.state.tolist(),
            "rotor_speed": self.rotor_speed.tolist(),
            "voltage": self.voltage.tolist(),
            "current": self.current.tolist(),
            "thrust": self.thrust.tolist(),
            "power": self.power,
            "residual": self.residual,
            "active_limits": list(self.active_limits),
            "condition": {
                "kind": c.kind,
                "yaw": c.yaw,
                "climb": c.climb,
                "forward": c.forward,
                "heading": c.heading,
                "turn_radius": c.turn_radius,
                "wind": list(c.wind),
            },
            "iterations": self.iterations,
            "wall_time": self.wall_time,
            "solver": self.solver,
        }
