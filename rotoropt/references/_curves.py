"""Reference trajectories with consistent velocity and acceleration feed-forward.

A reference is a frozen dataclass with a ``name``, ``step_from``/``step_to`` (the
start and target positions of step-like references, ``None`` otherwise) and
``sample(time) -> ReferenceSamples``. Positions are NED (m, z down, altitude is
``-z``), yaw in radians. References are plain numpy: they are trajectories, not
physics. Every derivative is analytic, so the feed-forward is the exact time
derivative of the position (and of the velocity).

The curved paths (:func:`circle`, :func:`figure_eight`, :func:`helix`) are
functions of a *progress time* ``s(t)`` whose rate ramps smoothly from 0 to 1
over ``ramp`` seconds (a quintic smoothstep), so the vehicle starts at rest with
zero feed-forward acceleration and reaches the steady path speed without a jump.
After the ramp ``s(t) = t - ramp / 2``: the steady motion lags a path without
ramp by half the ramp time.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rotoropt._util.checks import angle, number, vector3
from rotoropt._util.checks import times as _times
from rotoropt.physics._frames import wrap_angle

__all__ = [
    "Curve",
    "Hold",
    "ReferenceSamples",
    "Step",
    "Waypoints",
    "circle",
    "figure_eight",
    "helix",
    "hold",
    "step",
    "waypoints",
]

# Seconds between the points of a step sequence when `waypoints` gets no times.
_DEFAULT_DWELL = 5.0
# Shortest non-zero ramp-in (s): the feed-forward acceleration grows like 1 / ramp.
_MIN_RAMP = 1e-6


@dataclass(frozen=True)
class ReferenceSamples:
    """A reference sampled at given times (NED, SI units)."""

    time: np.ndarray
    """(N,) s."""
    position: np.ndarray
    """(N, 3) m, NED."""
    velocity: np.ndarray
    """(N, 3) m/s, NED; the time derivative of ``position``."""
    acceleration: np.ndarray
    """(N, 3) m/s^2, NED; the time derivative of ``velocity``."""
    yaw: np.ndarray
    """(N,) rad, wrapped to (-pi, pi]."""
    yaw_rate: np.ndarray
    """(N,) rad/s; the time derivative of the (unwrapped) yaw."""

    def as_array(self) -> np.ndarray:
        """The samples as one (N, 11) array in :data:`REFERENCE_FIELDS` order."""
        return np.column_stack(
            [self.position, self.velocity, self.acceleration, self.yaw, self.yaw_rate]
        )


# ---------------------------------------------------------------- helpers
def _yaw_option(yaw, *, path_allowed: bool):
    if isinstance(yaw, str):
        if path_allowed and yaw == "path":
            return "path"
        allowed = "a number (rad) or 'path'" if path_allowed else "a number (rad)"
        raise ValueError(f"yaw must be {allowed}, got {yaw!r}")
    return angle(number(yaw, "yaw"), "yaw")  # radians within a full turn (90 is not degrees)


def _constant(t: np.ndarray, position, yaw: float) -> ReferenceSamples:
    n = len(t)
    zeros = np.zeros((n, 3))
    return ReferenceSamples(
        time=t,
        position=np.tile(np.asarray(position, dtype=float), (n, 1)),
        velocity=zeros,
        acceleration=zeros.copy(),
        yaw=np.full(n, float(wrap_angle(np.float64(yaw)))),
        yaw_rate=np.zeros(n),
    )


# ---------------------------------------------------------------- hold and steps
@dataclass(frozen=True)
class Hold:
    """Hold one position and yaw (zero feed-forward)."""

    position: tuple[float, float, float]
    yaw: float
    name: str = field(default="hold", init=False)
    step_from: None = field(default=None, init=False)
    step_to: None = field(default=None, init=False)

    def sample(self, time: np.ndarray) -> ReferenceSamples:
        """Sample at ``time`` (N,) s."""
        return _constant(_times(time), self.position, self.yaw)


@dataclass(frozen=True)
class Step:
    """An ideal position (and yaw) step at ``t = at``, zero feed-forward."""

    step_from: tuple[float, float, float]
    step_to: tuple[float, float, float]
    yaw: float
    start_yaw: float
    at: float
    name: str = field(default="step", init=False)

    def sample(self, time: np.ndarray) -> ReferenceSamples:
        """Sample at ``time`` (N,) s; the target is in force from ``t >= at``."""
        t = _times(time)
        after = t >= self.at
        samples = _constant(t, self.step_from, self.start_yaw)
        position = np.where(after[:, None], np.asarray(self.step_to), samples.position)
        yaw = np.where(after, wrap_angle(np.float64(self.yaw)), samples.yaw)
        return ReferenceSamples(
            t, position, samples.velocity, samples.acceleration, yaw, samples.yaw_rate
        )


@dataclass(frozen=True)
class Waypoints:
    """A sequence of position steps, or straight segments flown at constant speed."""

    points: tuple[tuple[float, float, float], ...]
    times: tuple[float, ...]
    """Time (s) at which the reference is at each point (steps: jumps to it)."""
    speed: float | None
    """Segment speed (m/s), or ``None`` for a sequence of steps."""
    yaw: float
    name: str = field(default="waypoints", init=False)
    step_from: None = field(default=None, init=False)
    step_to: None = field(default=None, init=False)

    def sample(self, time: np.ndarray) -> ReferenceSamples:
        """Sample at ``time`` (N,) s; before ``times[0]`` and after ``times[-1]`` it holds."""
        t = _times(time)
        points = np.asarray(self.points)
        knots = np.asarray(self.times)
        samples = _constant(t, points[0], self.yaw)
        if self.speed is None:
            k = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, len(points) - 1)
            position = points[k]
            velocity = samples.velocity
        else:
            # Segment j runs from knots[j] to knots[j + 1] at constant velocity.
            k = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, len(points) - 2)
            span = knots[k + 1] - knots[k]
            direction = (points[k + 1] - points[k]) / span[:, None]
            fraction = np.clip(t - knots[k], 0.0, span)
            position = points[k] + direction * fraction[:, None]
            moving = (t >= knots[0]) & (t < knots[-1])
            velocity = np.where(moving[:, None], direction, 0.0)
        return ReferenceSamples(
            t, position, velocity, samples.acceleration, samples.yaw, samples.yaw_rate
        )


def hold(position=(0.0, 0.0, 0.0), *, yaw: float = 0.0) -> Hold:
    """Hold ``position`` (3,) NED m with heading ``yaw`` (rad)."""
    return Hold(vector3(position, "position"), angle(number(yaw, "yaw"), "yaw"))


def step(
    target,
    *,
    start=(0.0, 0.0, 0.0),
    yaw: float = 0.0,
    start_yaw: float | None = None,
    at: float = 0.0,
) -> Step:
    """An ideal step from ``start`` to ``target`` (3,) NED m at time ``at`` (s).

    ``yaw`` (rad) is the heading after the step, ``start_yaw`` before it (default:
    ``yaw``, i.e. no yaw step). The feed-forward is zero: the step is ideal.
    """
    yaw = angle(number(yaw, "yaw"), "yaw")
    first_yaw = yaw if start_yaw is None else angle(number(start_yaw, "start_yaw"), "start_yaw")
    return Step(
        vector3(start, "start"), vector3(target, "target"), yaw, first_yaw, number(at, "at")
    )


def waypoints(points, *, times=None, speed: float | None = None, yaw: float = 0.0) -> Waypoints:
    """A sequence of waypoints (K, 3) NED m.

    Without ``speed``: a sequence of steps; the reference jumps to ``points[k]`` at
    ``times[k]`` (s, increasing; default every 5 s from 0) and holds the first point
    before ``times[0]``. With ``speed`` (m/s): straight segments flown at that
    constant speed from ``t = 0`` (``times`` must then be omitted); the velocity
    feed-forward is the segment velocity and the acceleration feed-forward is zero
    (the velocity jumps at the corners). The last point is held at the end.
    """
    array = np.asarray(points, dtype=float)
    if array.ndim != 2 or array.shape[1] != 3 or len(array) < 1:
        raise ValueError(f"points must have shape (K, 3) with K >= 1, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError("points must be finite")
    if speed is not None:
        if times is not None:
            raise ValueError("give either times (a step sequence) or speed (segments), not both")
        speed = number(speed, minimum=0.0, strict=True, name="speed")
        if len(array) < 2:
            raise ValueError("a segment path needs at least 2 points")
        lengths = np.linalg.norm(np.diff(array, axis=0), axis=1)
        if np.any(lengths == 0.0):
            raise ValueError("consecutive points must differ for a segment path")
        knots = np.concatenate([[0.0], np.cumsum(lengths / speed)])
    elif times is None:
        knots = _DEFAULT_DWELL * np.arange(len(array))
    else:
        knots = np.asarray(times, dtype=float)
        if knots.shape != (len(array),) or not np.all(np.isfinite(knots)):
            raise ValueError(f"times must have shape ({len(array)},), got {times!r}")
        if np.any(np.diff(knots) <= 0):
            raise ValueError(f"times must be strictly increasing, got {times!r}")
    return Waypoints(
        tuple(tuple(float(v) for v in row) for row in array),
        tuple(float(v) for v in knots),
        speed,
        angle(number(yaw, "yaw"), "yaw"),
    )


# ---------------------------------------------------------------- curved paths
def _progress(t: np.ndarray, ramp: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Progress time s(t) and its first two derivatives.

    ``ds/dt`` rises from 0 at ``t = 0`` to 1 at ``t = ramp`` as the quintic
    smoothstep ``10 r^3 - 15 r^4 + 6 r^5`` (``r = t / ramp``), whose own derivative
    is zero at both ends; ``s = 0`` for ``t <= 0`` and ``t - ramp / 2`` after the ramp.
    """
    if ramp == 0.0:
        inside = t >= 0.0
        return np.where(inside, t, 0.0), inside.astype(float), np.zeros_like(t)
    r = np.clip(t, 0.0, ramp) / ramp
    s_ramp = ramp * r**4 * (2.5 - 3.0 * r + r**2)
    rate = r**3 * (10.0 - 15.0 * r + 6.0 * r**2)
    rate_dot = 30.0 * r**2 * (1.0 - r) ** 2 / ramp
    after = t > ramp
    s = np.where(after, t - 0.5 * ramp, s_ramp)
    return s, np.where(after, 1.0, rate), np.where(after, 0.0, rate_dot)


def _circle_shape(s: np.ndarray, omega: float, radius: float):
    angle = omega * s
    c, si = np.cos(angle), np.sin(angle)
    zero = np.zeros_like(s)
    f = np.column_stack([radius * c, radius * si, zero])
    df = np.column_stack([-radius * omega * si, radius * omega * c, zero])
    ddf = np.column_stack([-radius * omega**2 * c, -radius * omega**2 * si, zero])
    return f, df, ddf


def _eight_shape(s: np.ndarray, omega: float, size: float):
    a = omega * s
    zero = np.zeros_like(s)
    f = np.column_stack([size * np.sin(a), 0.5 * size * np.sin(2 * a), zero])
    df = np.column_stack([size * omega * np.cos(a), size * omega * np.cos(2 * a), zero])
    ddf = np.column_stack(
        [-size * omega**2 * np.sin(a), -2 * size * omega**2 * np.sin(2 * a), zero]
    )
    return f, df, ddf


@dataclass(frozen=True)
class Curve:
    """A closed horizontal curve (optionally climbing) flown at a fixed period.

    ``shape`` is ``"circle"`` (``size`` = radius) or ``"figure_eight"`` (``size`` =
    half-extent along north; the eight spans ``2 size`` north and ``size`` east).
    """

    name: str
    size: float
    period: float
    center: tuple[float, float, float]
    yaw: float | str
    ramp: float
    climb_rate: float = 0.0
    """m/s, positive up (z decreases)."""
    step_from: None = field(default=None, init=False)
    step_to: None = field(default=None, init=False)

    def sample(self, time: np.ndarray) -> ReferenceSamples:
        """Sample at ``time`` (N,) s; at rest at the start point for ``t <= 0``."""
        t = _times(time)
        s, rate, rate_dot = _progress(t, self.ramp)
        omega = 2.0 * np.pi / self.period
        shape = _eight_shape if self.name == "figure_eight" else _circle_shape
        f, df, ddf = shape(s, omega, self.size)
        climb = np.array([0.0, 0.0, -self.climb_rate])
        f = f + s[:, None] * climb
        df = df + climb
        # Chain rule through the progress time: d/dt = rate d/ds.
        position = np.asarray(self.center) + f
        velocity = df * rate[:, None]
        acceleration = ddf * rate[:, None] ** 2 + df * rate_dot[:, None]
        if self.yaw == "path":
            # Heading of the horizontal path tangent (defined even while at rest).
            yaw = np.arctan2(df[:, 1], df[:, 0])
            turn = (df[:, 0] * ddf[:, 1] - df[:, 1] * ddf[:, 0]) / (df[:, 0] ** 2 + df[:, 1] ** 2)
            yaw_rate = turn * rate
        else:
            yaw = np.full(len(t), float(self.yaw))
            yaw_rate = np.zeros(len(t))
        return ReferenceSamples(t, position, velocity, acceleration, wrap_angle(yaw), yaw_rate)


def _curve(name, size, period, center, yaw, ramp, climb_rate=0.0) -> Curve:
    period = number(period, minimum=0.0, strict=True, name="period")
    ramp = period if ramp is None else float(ramp)
    if not (np.isfinite(ramp) and (ramp == 0.0 or ramp >= _MIN_RAMP)):
        raise ValueError(f"ramp must be 0 or a finite number >= {_MIN_RAMP} s, got {ramp!r}")
    return Curve(
        name,
        number(size, minimum=0.0, strict=True, name="radius" if name != "figure_eight" else "size"),
        period,
        vector3(center, "center"),
        _yaw_option(yaw, path_allowed=True),
        ramp,
        number(climb_rate, "climb_rate"),
    )


def circle(
    radius: float,
    period: float,
    *,
    center=(0.0, 0.0, -1.0),
    yaw: float | str = 0.0,
    ramp: float | None = None,
) -> Curve:
    """A horizontal circle of ``radius`` (m) flown once every ``period`` (s).

    It starts at rest at ``center + (radius, 0, 0)`` (NED m) and turns clockwise seen
    from above (north towards east). The angular rate ramps in smoothly over
    ``ramp`` seconds (default: one period; ``0`` starts at full speed, with a
    velocity jump at ``t = 0``; otherwise at least 1e-6 s). ``yaw`` is a fixed
    heading (rad) or ``"path"`` to face along the direction of travel.
    """
    return _curve("circle", radius, period, center, yaw, ramp)


def figure_eight(
    size: float,
    period: float,
    *,
    center=(0.0, 0.0, -1.0),
    yaw: float | str = 0.0,
    ramp: float | None = None,
) -> Curve:
    """A horizontal figure-eight ``(size sin a, size/2 sin 2a)``, ``a = 2 pi s / period``.

    It spans ``2 size`` (m) north and ``size`` east, is centred on (and starts at)
    ``center``; ``ramp`` and ``yaw`` as for :func:`circle`.
    """
    return _curve("figure_eight", size, period, center, yaw, ramp)


def helix(
    radius: float,
    period: float,
    climb_rate: float,
    *,
    center=(0.0, 0.0, -1.0),
    yaw: float | str = 0.0,
    ramp: float | None = None,
) -> Curve:
    """A :func:`circle` that climbs at ``climb_rate`` (m/s, positive up) once ramped in.

    The climb ramps in with the same progress time as the turn, so the vertical
    feed-forward is smooth too.
    """
    return _curve("helix", radius, period, center, yaw, ramp, climb_rate)
