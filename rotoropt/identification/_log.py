"""A flight log as the identification sees it: uniformly sampled states and rotor inputs.

Every reader (:mod:`._readers`, :mod:`._ulog`) produces a :class:`FlightLog` in rotoropt's
conventions (docs/conventions.md): NED position, FRD body velocity, ZYX Euler angles,
body rates, rotor speeds in rad/s, voltages in V. A signal that was not logged is a column
of NaN; single NaN samples (dropouts) are allowed too and are left out of the fit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rotoropt.physics._rigid_body import N_BODY_STATES, STATE_NAMES

__all__ = ["FlightLog", "resample"]


def _checked_time(value, source: str) -> np.ndarray:
    time = np.asarray(value, dtype=float).ravel()
    if time.size < 3 or not np.all(np.isfinite(time)):
        raise ValueError(f"{source}: time must hold at least 3 finite samples, got {time.size}")
    step = np.diff(time)
    if np.any(step <= 0):
        k = int(np.argmax(step <= 0))
        raise ValueError(
            f"{source}: time must increase, but time[{k + 1}] = {time[k + 1]!r} "
            f"<= time[{k}] = {time[k]!r}"
        )
    # A logger's clock jitters by microseconds; 1 % of a step is not a different grid.
    if np.ptp(step) > 0.01 * np.median(step):
        raise ValueError(
            f"{source}: samples are not uniform (steps {step.min():.4g} .. "
            f"{step.max():.4g} s); resample the log first (rotoropt.identification.resample)"
        )
    return time


def _checked_state(value, n: int, source: str) -> np.ndarray:
    state = np.array(value, dtype=float)
    if state.shape != (n, N_BODY_STATES):
        raise ValueError(f"{source}: state has shape {state.shape}; expected ({n}, 12)")
    if np.any(np.isinf(state)):
        raise ValueError(f"{source}: state holds infinite values")
    psi = state[:, 8]
    good = np.isfinite(psi)
    psi[good] = np.unwrap(psi[good])  # a yaw through +-pi is no 2 pi jump in a residual
    return state


@dataclass(frozen=True)
class FlightLog:
    """Logged signals on one uniform time grid, SI units, rotoropt's frames.

    Parameters
    ----------
    time : (N,) array, s
        Uniform sample times (see :func:`resample` for logs that are not).
    state : (N, 12) array
        The rigid-body state in CONVENTIONS.md order (NED m, body m/s, rad, rad/s); NaN
        where a signal was not measured. Yaw is unwrapped on construction.
    rotor_speed : (N, n) array or None
        Measured rotor speeds (rad/s), each the mean over its sample interval
        ``[time[k], time[k+1])``, as ESC telemetry counts commutations over an interval.
        (Instantaneous samples of a speed loop's ripple alias: at 100 Hz a rotoropt
        flight's sampled speeds bias the fitted inertia by 4 %; the means do not.)
    voltage : (N, n) array or None
        Motor voltages (V) held over each sample interval. With voltages and no rotor
        speeds, the speeds are estimated through the motor model.
    source : str
        Where the log came from, for messages and the identified vehicle's ``source``.
    rotor_speed_variance : (N, n) array or None
        Each rotor speed's variance over its sample interval (rad^2/s^2: the interval's
        mean square minus the square of its mean), when the source holds it (a
        simulator's speeds at its own rate, :func:`log_from_flight`). Thrust and torque go
        with the square of the speed, so the fit feeds it to the model's terms quadratic
        in the speed; None (ESC telemetry, which counts only the mean) means zero.
    rotor_speed_instant : (N, n) array or None
        Each rotor's speed at the sample instants ``time[k]`` (rad/s), when the source
        holds it (a simulator's states, :func:`log_from_flight`). The rotors' angular
        momentum follows the speed at each instant, which the interval means do not
        hold: with it the fit's speed profile passes through these values (the rotor
        inertia's reaction over an interval is then exact). None: the profile is the
        spline through the means.
    """

    time: np.ndarray
    state: np.ndarray
    rotor_speed: np.ndarray | None = None
    voltage: np.ndarray | None = None
    source: str = "<log>"
    rotor_speed_variance: np.ndarray | None = None
    rotor_speed_instant: np.ndarray | None = None

    def __post_init__(self) -> None:
        time = _checked_time(self.time, self.source)
        state = _checked_state(self.state, time.size, self.source)
        object.__setattr__(self, "time", time)
        object.__setattr__(self, "state", state)
        n = None
        for name in ("rotor_speed", "voltage"):
            value = getattr(self, name)
            if value is None:
                continue
            array = np.array(value, dtype=float)
            if array.ndim != 2 or array.shape[0] != time.size:
                raise ValueError(
                    f"{self.source}: {name} has shape {array.shape}; expected ({time.size}, n)"
                )
            if n is not None and array.shape[1] != n:
                raise ValueError(
                    f"{self.source}: rotor_speed has {n} rotors but voltage {array.shape[1]}"
                )
            n = array.shape[1]
            object.__setattr__(self, name, array)
        self._check_rotor_inputs()
        self._check_variance()
        self._check_instant()

    def _speed_like(self, name: str) -> np.ndarray:
        array = np.array(getattr(self, name), dtype=float)
        if self.rotor_speed is None or array.shape != self.rotor_speed.shape:
            shape = None if self.rotor_speed is None else self.rotor_speed.shape
            raise ValueError(
                f"{self.source}: {name} has shape {array.shape}; expected the rotor "
                f"speeds' shape {shape}"
            )
        return array

    def _check_instant(self) -> None:
        if self.rotor_speed_instant is None:
            return
        instant = self._speed_like("rotor_speed_instant")
        if not np.all(np.isfinite(instant)):
            k = int(np.argmax(~np.isfinite(instant)) // instant.shape[1])
            raise ValueError(
                f"{self.source}: rotor_speed_instant must be finite; sample {k} holds "
                f"{instant[k]!r}"
            )
        object.__setattr__(self, "rotor_speed_instant", instant)

    def _check_variance(self) -> None:
        if self.rotor_speed_variance is None:
            return
        variance = self._speed_like("rotor_speed_variance")
        # A variance from E[w^2] - E[w]^2 may round to slightly below zero, never by more
        # than a few ulps of the mean square.
        floor = -1e-9 * np.nan_to_num(self.rotor_speed) ** 2 - 1e-12
        if np.any(np.isinf(variance)) or np.any(variance < floor):
            k = int(np.argmax(np.isinf(variance) | (variance < floor)) // variance.shape[1])
            raise ValueError(
                f"{self.source}: rotor_speed_variance must be finite and >= 0; sample {k} "
                f"holds {variance[k]!r}"
            )
        object.__setattr__(self, "rotor_speed_variance", variance)

    def _check_rotor_inputs(self) -> None:
        if self.rotor_speed is None and self.voltage is None:
            raise ValueError(
                f"{self.source}: the log has neither rotor speeds nor motor voltages; "
                "identification needs the rotors' inputs"
            )
        if self.voltage is not None and not np.all(np.isfinite(self.voltage)):
            raise ValueError(f"{self.source}: voltage holds non-finite values")
        if (
            self.rotor_speed is not None
            and self.voltage is None
            and not np.all(np.isfinite(self.rotor_speed))
        ):
            raise ValueError(
                f"{self.source}: rotor_speed holds non-finite values and no voltages are "
                "logged to drive the motor model instead"
            )

    @property
    def dt(self) -> float:
        """Sample interval (s)."""
        return float((self.time[-1] - self.time[0]) / (self.time.size - 1))

    @property
    def n_rotors(self) -> int:
        array = self.rotor_speed if self.rotor_speed is not None else self.voltage
        return int(array.shape[1])

    @property
    def measured(self) -> tuple[str, ...]:
        """Names of the state signals that hold at least one sample."""
        return tuple(
            name for k, name in enumerate(STATE_NAMES) if np.any(np.isfinite(self.state[:, k]))
        )

    def window(self, start: float, stop: float) -> FlightLog:
        """The samples with ``start <= time <= stop`` (s)."""
        keep = (self.time >= start) & (self.time <= stop)
        return FlightLog(
            self.time[keep],
            self.state[keep],
            None if self.rotor_speed is None else self.rotor_speed[keep],
            None if self.voltage is None else self.voltage[keep],
            self.source,
            None if self.rotor_speed_variance is None else self.rotor_speed_variance[keep],
            None if self.rotor_speed_instant is None else self.rotor_speed_instant[keep],
        )


def _interpolate(time: np.ndarray, t: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Linear interpolation column by column; NaN outside a column's measured span."""
    values = np.asarray(values, dtype=float).reshape(len(t), -1)
    out = np.full((time.size, values.shape[1]), np.nan)
    for k in range(values.shape[1]):
        good = np.isfinite(values[:, k])
        if good.sum() >= 2:
            out[:, k] = np.interp(time, t[good], values[good, k], left=np.nan, right=np.nan)
    return out


def _block_mean(time: np.ndarray, t: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Mean of a held signal over each new interval ``[time[k], time[k+1])`` (zero-order
    hold in, zero-order hold out: the held value that gives the same impulse)."""
    values = np.asarray(values, dtype=float).reshape(len(t), -1)
    # The held signal's integral at each new sample time, then differences.
    widths = np.diff(t, append=t[-1] + (t[-1] - t[-2]))
    cumulative = np.vstack([np.zeros(values.shape[1]), np.cumsum(values * widths[:, None], 0)])
    edges = np.append(t, t[-1] + widths[-1])
    integral = np.column_stack(
        [np.interp(time, edges, cumulative[:, k]) for k in range(values.shape[1])]
    )
    step = time[1] - time[0]
    mean = np.diff(integral, axis=0, append=integral[-1:] + values[-1] * step) / step
    return mean


def _sample_mean(
    time: np.ndarray, t: np.ndarray, values: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Mean and variance over each new interval ``[time[k], time[k+1])`` of a continuous
    signal sampled at instants ``t`` (the integrals of its linear interpolant and of that
    interpolant's square: exact for a signal linear between samples; a simulator's
    rotor-speed states are such samples)."""
    values = np.asarray(values, dtype=float).reshape(len(t), -1)
    widths = np.diff(t)[:, None]
    v0, v1 = values[:-1], values[1:]
    means = [0.5 * (v0 + v1) * widths, (v0**2 + v0 * v1 + v1**2) / 3.0 * widths]
    # The integrals at the new times: up to the sample before, plus the part of the next
    # step, exact for the linear interpolant (and its square).
    k = np.clip(np.searchsorted(t, time, side="right") - 1, 0, len(t) - 2)
    h = (time - t[k])[:, None]
    slope = (values[k + 1] - values[k]) / (t[k + 1] - t[k])[:, None]
    parts = [
        h * values[k] + 0.5 * h**2 * slope,
        h * values[k] ** 2 + h**2 * values[k] * slope + h**3 * slope**2 / 3.0,
    ]
    step = time[1] - time[0]
    out = []
    for steps, part, last in zip(means, parts, (values[-1], values[-1] ** 2), strict=True):
        cumulative = np.vstack([np.zeros(values.shape[1]), np.cumsum(steps, axis=0)])
        integral = cumulative[k] + part
        out.append(np.diff(integral, axis=0, append=integral[-1:] + last * step) / step)
    mean, square = out
    return mean, square - mean**2


def resample(
    *,
    rate: float,
    state_time,
    state,
    speed_time=None,
    rotor_speed=None,
    voltage_time=None,
    voltage=None,
    source: str = "<log>",
    speed_held: bool = True,
) -> FlightLog:
    """Align signals logged at different times onto one uniform grid at ``rate`` Hz.

    States (samples at instants) are interpolated linearly; rotor speeds and voltages
    are averaged over each new interval (see :class:`FlightLog`). The grid spans
    the times where every given signal has data.

    Parameters
    ----------
    rate : float, Hz
        The new sample rate.
    state_time, state : (Ns,), (Ns, 12)
        Samples of the 12 states (NaN where missing).
    speed_time, rotor_speed : (Nw,), (Nw, n), optional
        Rotor speeds, each held until the next (``speed_held``, as ESC telemetry reports
        a count over its interval) or samples at instants of the continuous speed (a
        simulator's states, ``speed_held=False``; the log then carries their variance
        over each interval and their values at the new sample times too,
        :attr:`FlightLog.rotor_speed_variance` and :attr:`FlightLog.rotor_speed_instant`).
    voltage_time, voltage : (Nv,), (Nv, n), optional
    """
    if not (isinstance(rate, int | float) and np.isfinite(rate) and rate > 0):
        raise ValueError(f"rate = {rate!r}: must be a positive sample rate in Hz")
    spans = [np.asarray(state_time, dtype=float)]
    if rotor_speed is not None:
        spans.append(np.asarray(speed_time, dtype=float))
    if voltage is not None:
        spans.append(np.asarray(voltage_time, dtype=float))
    start = max(s[0] for s in spans)
    stop = min(s[-1] for s in spans)
    if not stop > start:
        raise ValueError(f"{source}: the logged signals do not overlap in time")
    grid = start + np.arange(int(np.floor((stop - start) * rate + 1e-9)) + 1) / rate
    speeds, variance, instant = None, None, None
    if rotor_speed is not None and speed_held:
        # Held counts carry only their means: what the speed did inside is unknown.
        speeds = _block_mean(grid, spans[1], rotor_speed)
    elif rotor_speed is not None:
        speeds, variance = _sample_mean(grid, spans[1], rotor_speed)
        instant = _interpolate(grid, spans[1], rotor_speed)
        if not (np.all(np.isfinite(variance)) and np.all(np.isfinite(instant))):
            # Dropouts: the voltages then drive the rotors, and a partial variance or
            # instant would mislead; the means alone, as before.
            variance, instant = None, None
    return FlightLog(
        grid,
        _interpolate(grid, spans[0], state),
        speeds,
        None if voltage is None else _block_mean(grid, np.asarray(voltage_time), voltage),
        source,
        variance,
        instant,
    )
