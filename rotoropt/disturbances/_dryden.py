"""Dryden turbulence (MIL-F-8785C, MIL-HDBK-1797) as a sampled time series.

The standard's spectra, one-sided over the spatial frequency ``Omega >= 0`` (rad/m), so that
``integral_0^inf Phi dOmega = sigma^2``::

    Phi_u(Omega) = sigma_u^2 (2 L_u / pi) / (1 + (L_u Omega)^2)
    Phi_v(Omega) = sigma_v^2 (L_v / pi) (1 + 3 (L_v Omega)^2) / (1 + (L_v Omega)^2)^2
    Phi_w(Omega) = sigma_w^2 (L_w / pi) (1 + 3 (L_w Omega)^2) / (1 + (L_w Omega)^2)^2

Frozen turbulence carried past at the airspeed ``V`` (Taylor's hypothesis) has the temporal
frequency ``omega = V Omega`` (rad/s) and the one-sided PSD ``Phi(omega / V) / V`` per rad/s,
or ``S(f) = (2 pi / V) Phi(2 pi f / V)`` per Hz (what ``scipy.signal.welch`` estimates with
its defaults, ``integral_0^inf S df = sigma^2``). The shaping filters::

    H_u(s) = sigma_u sqrt(2 L_u / (pi V)) / (1 + L_u s / V)
    H_v(s) = sigma_v sqrt(L_v / (pi V)) (1 + sqrt(3) L_v s / V) / (1 + L_v s / V)^2

(``H_w`` as ``H_v``) give ``|H(j omega)|^2 = Phi(omega / V) / V`` from white noise of unit
one-sided PSD per rad/s, i.e. of autocorrelation ``pi delta(tau)``. The lateral and vertical
length scales are MIL-F-8785C's; MIL-HDBK-1797 writes the same spectra with scales half as
long (its ``2 L_v`` is the ``L_v`` here).

Axes: the longitudinal component ``u`` is along the horizontal mean wind (the direction the
air moves towards), ``w`` is down and ``v`` completes the right-handed set (to the right of
the mean wind seen from above), as the standard's low-altitude model aligns them.

Each filter is a cascade of identical first-order lags, a linear stochastic differential
equation ``dx = A x dt + B dW`` sampled exactly: ``x[k+1] = Phi x[k] + e[k]`` with
``Phi = expm(A dt)`` and ``e[k] ~ N(0, Q(dt))``, ``Q = P - Phi P Phi^T``, where ``P`` is the
stationary covariance (the Lyapunov solution), from which ``x[0]`` is drawn too. The samples
are then the continuous process at the sample times, for any (also uneven) ``dt``: the variance is
``sigma^2`` at every step, and the spectrum of the sequence is the standard's, folded
(aliased) about the Nyquist frequency.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_continuous_lyapunov
from scipy.signal import lfilter

from rotoropt._util.checks import number, times, vector3

__all__ = ["Turbulence"]

_WHITE_NOISE_INTENSITY = math.pi
"""Autocorrelation ``pi delta(tau)`` of the filters' input: unit one-sided PSD per rad/s."""


@dataclass(frozen=True)
class Turbulence:
    """Dryden turbulence per MIL-F-8785C, in axes that follow the mean wind.

    The formulas, the PSD convention and the discretisation are in the module docstring of
    ``rotoropt/disturbances/_dryden.py`` and in ``docs/references-and-disturbances.md``.
    ``sigma`` and ``length_scale`` are per turbulence axis: ``u`` along the horizontal mean
    wind, ``v`` lateral (right of it, seen from above), ``w`` down.
    """

    sigma: tuple[float, float, float]
    """(3,) m/s, ``(sigma_u, sigma_v, sigma_w)`` (>= 0); a number means all three."""
    length_scale: tuple[float, float, float] = (200.0, 200.0, 50.0)
    """(3,) m, > 0: ``(L_u, L_v, L_w)`` in MIL-F-8785C's form."""
    airspeed: float | None = None
    """m/s, > 0: the speed ``V`` that carries the frozen turbulence past the vehicle. ``None``:
    the mean wind speed ``|Disturbances.wind|`` (a vehicle holding its position)."""
    heading: float | None = None
    """rad, from north towards east: direction of the ``u`` axis. ``None``: the direction
    the horizontal mean wind blows towards. Needed in a calm mean wind."""

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "sigma", vector3(self.sigma, "Turbulence.sigma", broadcast=True, minimum=0.0)
        )
        length = vector3(
            self.length_scale, "Turbulence.length_scale", broadcast=True, minimum=0.0, strict=True
        )
        object.__setattr__(self, "length_scale", length)
        if self.airspeed is not None:
            airspeed = number(self.airspeed, "Turbulence.airspeed", minimum=0.0, strict=True)
            object.__setattr__(self, "airspeed", airspeed)
        if self.heading is not None:
            object.__setattr__(self, "heading", number(self.heading, "Turbulence.heading"))

    def frame(self, mean_wind=(0.0, 0.0, 0.0)) -> tuple[float, np.ndarray]:
        """Airspeed ``V`` (m/s) and the (3, 3) matrix whose columns are the u, v, w axes in NED.

        Raises
        ------
        ValueError
            A calm (horizontal) mean wind leaves the airspeed or the axes undefined and
            ``airspeed`` or ``heading`` is not given.
        """
        wind = np.asarray(vector3(mean_wind, "mean wind"))
        horizontal = math.hypot(wind[0], wind[1])
        missing = [
            name
            for name, value, needed in (
                ("airspeed", self.airspeed, np.linalg.norm(wind) == 0),
                ("heading", self.heading, horizontal == 0),
            )
            if value is None and needed
        ]
        if missing:
            raise ValueError(
                f"Turbulence needs a horizontal mean wind (Disturbances.wind) to set its "
                f"airspeed and axes, or an explicit Turbulence.{' and .'.join(missing)}; "
                f"the mean wind is {tuple(wind.tolist())} m/s"
            )
        airspeed = float(np.linalg.norm(wind)) if self.airspeed is None else self.airspeed
        if self.heading is None:
            along = np.array([wind[0], wind[1], 0.0]) / horizontal
        else:
            along = np.array([math.cos(self.heading), math.sin(self.heading), 0.0])
        down = np.array([0.0, 0.0, 1.0])
        return airspeed, np.column_stack([along, np.cross(down, along), down])

    def correlation_time(self, mean_wind=(0.0, 0.0, 0.0)) -> np.ndarray:
        """(3,) s: ``L / V`` per axis, the time constant of each filter's lags."""
        airspeed, _ = self.frame(mean_wind)
        return np.asarray(self.length_scale) / airspeed

    def wind(
        self, time: np.ndarray, rng: np.random.Generator, mean_wind=(0.0, 0.0, 0.0)
    ) -> np.ndarray:
        """Turbulent velocity (N, 3), NED m/s, at ``time`` (N,) s, non-decreasing.

        ``mean_wind`` (3,) NED m/s sets the axes and, by default, the airspeed. The draws
        from ``rng`` are one (5, N) array of standard normals (row 0 for ``u``, rows 1-2
        for ``v``, 3-4 for ``w``), so the same generator state gives the same series.
        """
        t = times(time)
        if np.any(np.diff(t) < 0):
            raise ValueError("time must be non-decreasing")
        airspeed, axes = self.frame(mean_wind)
        draws = rng.standard_normal((5, len(t)))
        if len(t) == 0:
            return np.empty((0, 3))
        rows = (slice(0, 1), slice(1, 3), slice(3, 5))
        local = [
            _sample_axis(sigma, length / airspeed, 1 if axis == 0 else 2, t, draws[row])
            for axis, (sigma, length, row) in enumerate(
                zip(self.sigma, self.length_scale, rows, strict=True)
            )
        ]
        # NED = sum over turbulence axes of component x axis direction (columns of ``axes``)
        return np.column_stack([sum(axes[i, j] * local[j] for j in range(3)) for i in range(3)])


def shaping_filter(sigma: float, time_constant: float, order: int):
    """``(A, B, C)`` of ``H_u`` (``order`` 1) or ``H_v``, ``H_w`` (``order`` 2), ``T = L / V``.

    A cascade of ``order`` lags ``1 / (1 + T s)`` with states ``x_1`` (first lag) ... ;
    ``H_v = K (sqrt(3) / (1 + T s) + (1 - sqrt(3)) / (1 + T s)^2)``, ``K = sigma
    sqrt(L / (pi V))``, is the partial-fraction form of the standard's second-order filter.
    """
    tau = time_constant
    a = (np.eye(order, k=-1) - np.eye(order)) / tau
    b = np.zeros((order, 1))
    b[0, 0] = 1.0 / tau
    if order == 1:
        c = np.array([[sigma * math.sqrt(2.0 * tau / math.pi)]])
    else:
        gain = sigma * math.sqrt(tau / math.pi)
        c = gain * np.array([[math.sqrt(3.0), 1.0 - math.sqrt(3.0)]])
    return a, b, c


def stationary_covariance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``P`` with ``A P + P A^T + B q B^T = 0``: the covariance of the filter's states."""
    return solve_continuous_lyapunov(a, -_WHITE_NOISE_INTENSITY * (b @ b.T))


def exact_step(a: np.ndarray, p: np.ndarray, dt) -> tuple[np.ndarray, np.ndarray]:
    """``(Phi, Q)`` of the stationary ``dx = A x dt + B dW`` over steps ``dt`` (s).

    ``dt`` a number or an (N,) array (then ``Phi``, ``Q`` are (N, n, n)). ``Phi = expm(A dt)``,
    in closed form for the cascade ``A = (N - I) / T`` (``N`` the ones below the diagonal):
    ``exp(-dt / T) sum_m (dt / T)^m N^m / m!``. ``Q = P - Phi P Phi^T`` is the covariance of
    the noise the step adds, which is the integral ``int_0^dt Phi(s) B q B^T Phi(s)^T ds`` by
    stationarity (Van Loan's block exponential gives the same but needs ``expm(-A dt)``,
    which overflows for ``dt >> L / V``).
    """
    order = a.shape[0]
    tau = -1.0 / a[0, 0]
    ratio = np.asarray(dt, dtype=float)[..., None, None] / tau
    shift = np.eye(order, k=-1)
    series = sum(
        ratio**m * np.linalg.matrix_power(shift, m) / math.factorial(m) for m in range(order)
    )
    phi = np.exp(-ratio) * series
    q = p - phi @ p @ np.swapaxes(phi, -1, -2)
    return phi, 0.5 * (q + np.swapaxes(q, -1, -2))


def _sample_axis(sigma, tau, order, t, draws) -> np.ndarray:
    """One turbulence component (N,) at the times ``t``; ``draws`` (order, N) ~ N(0, 1)."""
    a, b, c = shaping_filter(sigma, tau, order)
    p = stationary_covariance(a, b)
    states = np.empty((order, len(t)))  # one contiguous row per state
    states[:, 0] = _square_root(p) @ draws[:, 0]
    steps = np.diff(t)
    if len(steps) and np.ptp(steps) <= 1e-9 * np.mean(steps):
        phi, q = exact_step(a, p, float(np.mean(steps)))
        root = _square_root(q)
        # Phi is lower triangular (a cascade): each state is a first-order recursion driven
        # by its noise e[k] = (root @ draws)[i] and the states before it.
        for i in range(order):
            drive = sum(root[i, j] * draws[j, 1:] for j in range(order))
            drive = drive + sum(phi[i, j] * states[j, :-1] for j in range(i))
            states[i, 1:], _ = lfilter(
                [1.0], [1.0, -phi[i, i]], drive, zi=[phi[i, i] * states[i, 0]]
            )
    else:
        phi, q = exact_step(a, p, steps)
        noise = np.einsum("kij,jk->ik", _square_root(q), draws[:, 1:])
        for k in range(len(steps)):
            states[:, k + 1] = phi[k] @ states[:, k] + noise[:, k]
    return c[0] @ states


def _square_root(covariance: np.ndarray) -> np.ndarray:
    """``F`` with ``F F^T = covariance`` (n, n) or (N, n, n), positive semi-definite.

    An eigen-decomposition, not Cholesky: for a step ``dt << L / V`` the noise of a
    second-order filter is nearly of rank one (it enters through the first lag only), and
    rounding can leave an eigenvalue at ``-1e-20``; it is clipped to 0.
    """
    values, vectors = np.linalg.eigh(covariance)
    return vectors * np.sqrt(np.clip(values, 0.0, None))[..., None, :]
