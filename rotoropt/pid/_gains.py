"""Gains of the cascaded PID: a frozen dataclass, its flat vector layout and the defaults.

The gains are in normalised units: every loop commands an acceleration (m/s^2 or
rad/s^2) and the controller multiplies by the mass and inertia of its model, so
the same numbers suit a 30 g and a 10 kg vehicle once the bandwidths fit the
motors. Inside the closed loop the gains are one flat input vector
(:meth:`PidGains.vector`, layout :data:`GAIN_NAMES`), so one built or compiled
closed loop serves any gains and can be differentiated with respect to them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from rotoropt.errors import GainsError

__all__ = [
    "GAIN_NAMES",
    "GAIN_SPEC",
    "GainLayout",
    "PidGains",
    "default_gains",
    "gain_layout",
]

_AXES = ("x", "y", "z")
_ANGLES = ("roll", "pitch", "yaw")

# (name, unit, lower bound, upper bound, TOML table, TOML key, index or None, degrees?)
GAIN_SPEC: list[tuple[str, str, float, float, str, str, int | None, bool]] = []


def _add(names, unit, lower, upper, table, key, degrees=False):
    if isinstance(names, str):
        GAIN_SPEC.append((names, unit, lower, upper, table, key, None, degrees))
    else:
        for k, name in enumerate(names):
            GAIN_SPEC.append((name, unit, lower, upper, table, key, k, degrees))


_add([f"pos_p_{a}" for a in _AXES], "1/s", 0.0, 20.0, "position", "p")
_add([f"vel_p_{a}" for a in _AXES], "1/s", 0.0, 100.0, "velocity", "p")
_add([f"vel_i_{a}" for a in _AXES], "1/s^2", 0.0, 200.0, "velocity", "i")
_add([f"vel_d_{a}" for a in _AXES], "-", 0.0, 2.0, "velocity", "d")
_add("vel_d_tau", "s", 1e-3, 1.0, "velocity", "d_tau")
_add([f"att_p_{a}" for a in _ANGLES], "1/s", 0.0, 200.0, "attitude", "p")
_add([f"rate_p_{a}" for a in _ANGLES], "1/s", 0.0, 1000.0, "rate", "p")
_add([f"rate_i_{a}" for a in _ANGLES], "1/s^2", 0.0, 20000.0, "rate", "i")
_add([f"rate_d_{a}" for a in _ANGLES], "-", 0.0, 1.0, "rate", "d")
_add("rate_d_tau", "s", 1e-4, 0.1, "rate", "d_tau")
_add("motor_p", "-", 0.0, 20.0, "motor", "p")
_add("idle", "-", 0.0, 0.5, "motor", "idle")
_add("max_tilt", "rad", 0.05, 1.4, "limits", "tilt_deg", degrees=True)
_add("max_speed_xy", "m/s", 0.1, 50.0, "limits", "speed_xy")
_add("max_climb", "m/s", 0.1, 30.0, "limits", "climb")
_add("max_descent", "m/s", 0.1, 30.0, "limits", "descent")
_add("max_accel_xy", "m/s^2", 0.1, 50.0, "limits", "accel_xy")
_add("max_accel_up", "m/s^2", 0.1, 50.0, "limits", "accel_up")
_add("max_accel_down", "m/s^2", 0.1, 9.0, "limits", "accel_down")
_add("max_rate_rp", "rad/s", 0.1, 40.0, "limits", "rate_rp_deg_s", degrees=True)
_add("max_yaw_rate", "rad/s", 0.05, 20.0, "limits", "yaw_rate_deg_s", degrees=True)
_add("max_yaw_accel", "rad/s^2", 0.05, 500.0, "limits", "yaw_accel_deg_s2", degrees=True)
_add("int_limit_xy", "m/s^2", 0.0, 20.0, "limits", "integral_xy")
_add("int_limit_z", "m/s^2", 0.0, 20.0, "limits", "integral_z")
_add("int_limit_rp", "rad/s^2", 0.0, 2000.0, "limits", "integral_rp")
_add("int_limit_yaw", "rad/s^2", 0.0, 2000.0, "limits", "integral_yaw")

GAIN_NAMES: tuple[str, ...] = tuple(row[0] for row in GAIN_SPEC)
"""Names of the entries of the flat gain vector, in order."""


@dataclass(frozen=True)
class GainLayout:
    """The flat gain vector: names, values, units and bounds, index by name."""

    names: tuple[str, ...]
    values: np.ndarray
    """(n_gains,) the gains, SI units (angles in rad)."""
    units: tuple[str, ...]
    lower: np.ndarray
    """(n_gains,) smallest sensible value of each entry (for tuning)."""
    upper: np.ndarray
    """(n_gains,) largest sensible value of each entry (for tuning)."""

    def index(self, name: str) -> int:
        """Position of ``name`` in the vector; :class:`KeyError` lists the names."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no gain {name!r}; gains are {list(self.names)}") from None


@dataclass(frozen=True)
class PidGains:
    """Gains, limits and loop rates of the cascaded PID (see ``docs/closed-loop.md``).

    ``values`` holds the flat vector in the order of :data:`GAIN_NAMES` (SI units,
    angles in rad); read one entry with ``gains["vel_p_x"]``. ``outer_rate`` (position
    and velocity loops) and ``inner_rate`` (attitude and rate loops) are in Hz and
    fix the structure of the closed loop, so they are not part of the vector.
    """

    values: tuple[float, ...]
    outer_rate: float = 100.0
    """Position and velocity loops, Hz."""
    inner_rate: float = 500.0
    """Attitude and rate loops and the allocation, Hz."""

    def __post_init__(self) -> None:
        values = tuple(float(v) for v in self.values)
        object.__setattr__(self, "values", values)
        if len(values) != len(GAIN_NAMES):
            raise GainsError(f"PidGains needs {len(GAIN_NAMES)} values, got {len(values)}")
        for name, value in zip(GAIN_NAMES, values, strict=True):
            if not math.isfinite(value) or value < 0:
                raise GainsError(f"gain {name} = {value!r}: must be finite and >= 0")
        named = dict(zip(GAIN_NAMES, values, strict=True))
        if named["idle"] >= 1:
            raise GainsError(
                f"idle = {named['idle']!r}: the idle speed is a fraction of omega_max and must "
                "be < 1, or the allocation has no speed range left"
            )
        if named["max_tilt"] >= math.pi / 2:
            raise GainsError(
                f"max_tilt = {math.degrees(named['max_tilt']):.4g} deg: must be < 90 deg; at "
                "90 deg the thrust has no vertical part left to hold the altitude"
            )
        for name in ("outer_rate", "inner_rate"):
            rate = getattr(self, name)
            if not (math.isfinite(rate) and rate > 0):
                raise GainsError(f"{name} = {rate!r} Hz: must be a positive rate")
        ratio = self.inner_rate / self.outer_rate
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise GainsError(
                f"inner_rate {self.inner_rate} Hz must be a whole multiple of outer_rate "
                f"{self.outer_rate} Hz"
            )

    def __getitem__(self, name: str) -> float:
        return self.values[gain_layout().index(name)]

    def vector(self) -> np.ndarray:
        """The flat gain vector (n_gains,), the closed loop's ``gains`` input."""
        return np.array(self.values)

    def layout(self) -> GainLayout:
        """Names, these values, units and bounds of the flat vector."""
        return replace(gain_layout(), values=self.vector())

    def with_values(self, **changes: float) -> PidGains:
        """A copy with some entries changed, by name: ``gains.with_values(pos_p_x=1.2)``."""
        layout = gain_layout()
        values = list(self.values)
        for name, value in changes.items():
            values[layout.index(name)] = value
        return replace(self, values=tuple(values))

    @classmethod
    def from_vector(
        cls, vector, *, outer_rate: float = 100.0, inner_rate: float = 500.0
    ) -> PidGains:
        """Gains from a flat vector in the order of :data:`GAIN_NAMES`."""
        vector = np.asarray(vector, dtype=float).ravel()
        return cls(tuple(vector), outer_rate=outer_rate, inner_rate=inner_rate)

    def as_dict(self) -> dict[str, float]:
        return dict(zip(GAIN_NAMES, self.values, strict=True))


def gain_layout() -> GainLayout:
    """The layout of the gain vector with zero values (names, units, bounds)."""
    return GainLayout(
        names=GAIN_NAMES,
        values=np.zeros(len(GAIN_NAMES)),
        units=tuple(row[1] for row in GAIN_SPEC),
        lower=np.array([row[2] for row in GAIN_SPEC]),
        upper=np.array([row[3] for row in GAIN_SPEC]),
    )


# ----------------------------------------------------------------- defaults
def default_gains(
    vehicle, *, dt: float = 1e-3, outer_rate: float = 100.0, inner_rate: float = 500.0
) -> PidGains:
    """Gains derived from the vehicle's parameters (a :class:`Vehicle` or :class:`Model`).

    The motor time constant at hover sets the speed feedback (``motor_p``, limited so
    the speed loop stays several physics steps ``dt`` slow) and the rate-loop crossover
    (60 deg phase margin against the closed speed loop and half an inner period of
    hold); each outer loop is about four times slower than the loop inside it.
    Limits follow from the thrust-to-weight ratio. See ``docs/closed-loop.md``.
    """
    from rotoropt._util.checks import positive
    from rotoropt.analysis._allocation import hover_rotor_speeds
    from rotoropt.model._resolve import as_model

    positive(dt, "dt", unit="s")
    positive(outer_rate, "outer_rate", unit="Hz")
    positive(inner_rate, "inner_rate", unit="Hz")
    model = as_model(vehicle)
    tau = float(np.max(_motor_time_constants(model, hover_rotor_speeds(model))))
    motor_p = float(np.clip(tau / (5 * dt) - 1, 0.0, 10.0))
    tau_closed = tau / (1 + motor_p)
    delay = 0.5 / inner_rate + 0.5 * dt
    w_rate = min(_crossover(tau_closed, delay, math.radians(60)), 2 * math.pi * inner_rate / 20)
    values = dict.fromkeys(GAIN_NAMES, 0.0)
    values.update(_loop_gains(w_rate, outer_rate))
    values["rate_d_tau"] = max(tau_closed / 2, 2 / inner_rate)
    values["motor_p"] = motor_p
    values["idle"] = 0.05
    values.update(_limits(model, values["idle"], w_rate))
    return PidGains(
        tuple(values[name] for name in GAIN_NAMES), outer_rate=outer_rate, inner_rate=inner_rate
    )


def _loop_gains(w_rate: float, outer_rate: float) -> dict[str, float]:
    """The cascade's gains from the rate-loop crossover ``w_rate`` (rad/s): each outer loop
    about four times slower than the loop inside it, the outer loops also well below
    their sampling rate ``outer_rate`` (Hz)."""
    values = {}
    w_att = w_rate / 4
    w_vel = min(w_att / 3.5, 2 * math.pi * outer_rate / 25)
    w_pos = w_vel / 3
    w_vel_z = min(1.5 * w_vel, 2 * math.pi * outer_rate / 25)
    for k, axis in enumerate(_AXES):
        w = w_vel_z if k == 2 else w_vel
        values[f"pos_p_{axis}"] = w_pos * (1.2 if k == 2 else 1.0)
        values[f"vel_p_{axis}"] = w
        values[f"vel_i_{axis}"] = w * w / 30
    values["vel_d_tau"] = 0.05
    for axis in ("roll", "pitch"):
        values[f"att_p_{axis}"] = w_att
        values[f"rate_p_{axis}"] = w_rate
        values[f"rate_i_{axis}"] = w_rate * w_rate / 10
        values[f"rate_d_{axis}"] = 0.0
    values["att_p_yaw"] = w_att / 2
    values["rate_p_yaw"] = w_rate / 3
    values["rate_i_yaw"] = (w_rate / 3) ** 2 / 10
    return values


def _limits(model, idle: float, w_rate: float) -> dict[str, float]:
    """Speed, tilt, acceleration, rate and integrator limits, from the thrust-to-weight
    ratio, the yaw authority above ``idle`` and the rate-loop crossover ``w_rate``."""
    values = {}
    g = model.vehicle.gravity
    thrust_to_weight = float(model.k_thrust @ model.omega_max**2) / model.vehicle.weight
    climb_accel = max(0.5 * (thrust_to_weight - 1) * g, 0.5)
    values["max_tilt"] = math.radians(35.0)
    values["max_speed_xy"] = 5.0
    values["max_climb"] = 3.0
    values["max_descent"] = 2.0
    values["max_accel_xy"] = 0.8 * g * math.tan(values["max_tilt"])
    values["max_accel_up"] = min(climb_accel, g)
    values["max_accel_down"] = 0.5 * g
    values["max_rate_rp"] = math.radians(220.0)
    values["max_yaw_rate"] = math.radians(90.0)
    values["max_yaw_accel"] = 0.5 * _yaw_authority(model, idle) / model.vehicle.inertia_matrix[2, 2]
    values["int_limit_xy"] = 0.3 * g
    values["int_limit_z"] = 0.3 * g
    values["int_limit_rp"] = 0.3 * w_rate * values["max_rate_rp"]
    values["int_limit_yaw"] = 0.3 * w_rate * values["max_yaw_rate"]
    return values


def _motor_time_constants(model, speed) -> np.ndarray:
    """Linearised motor time constants (n,) s at rotor speeds ``speed`` (rad/s)."""
    p = model.parameters
    get = lambda field: np.array(  # noqa: E731
        [p.values[p.index(f"{field}[{i}]")] for i in range(model.n_rotors)]
    )
    damping = (
        get("k_tau") * get("k_e") / get("resistance") + get("k_df") + 2 * get("k_torque") * speed
    )
    return get("rotor_inertia") / damping


def _yaw_authority(model, idle: float) -> float:
    """Largest yaw moment (N m) the rotors add at hover without changing thrust or roll/pitch."""
    from rotoropt.analysis._allocation import hover_rotor_speeds

    inverse = np.linalg.pinv(model.allocation)
    hover = hover_rotor_speeds(model) ** 2
    yaw = inverse[:, 3]
    lower, upper = (idle * model.omega_max) ** 2, model.omega_max**2
    with np.errstate(divide="ignore", invalid="ignore"):
        room = np.where(yaw > 0, (upper - hover) / yaw, (lower - hover) / yaw)
    room = room[np.abs(yaw) > 1e-12 * np.max(np.abs(yaw))]
    return float(np.min(np.abs(room)))


def _crossover(tau: float, delay: float, margin: float) -> float:
    """Crossover (rad/s) of ``w/(s (tau s + 1)) e^(-s delay)`` with phase margin ``margin``."""
    lo, hi = 1e-3, 1e5
    for _ in range(100):
        mid = math.sqrt(lo * hi)
        if math.atan(mid * tau) + mid * delay < math.pi / 2 - margin:
            lo = mid
        else:
            hi = mid
    return lo
