"""What :func:`identify` returns: values, uncertainty, identifiability, residuals."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rotoropt.vehicle._parts import Vehicle

__all__ = ["Identifiability", "IdentificationResult", "identifiability"]

#: Two-sided 95 % quantile of the normal distribution.
Z95 = 1.959963984540054
#: Singular values below this fraction of the largest count as zero: the relative
#: sensitivity of a parameter the data cannot see is at rounding level of the others'.
RANK_TOLERANCE = 1e-7
#: Correlations beyond this name a pair the data separate poorly.
CORRELATION_LIMIT = 0.95


@dataclass(frozen=True)
class Identifiability:
    """Rank and conditioning of the sensitivity of the residuals to the relative unknowns
    ``theta_j / theta_j0`` (nodes eliminated), from the Fisher information ``F = S^T S``."""

    rank: int
    """Numerical rank of ``S`` (singular values above ``1e-7`` of the largest)."""
    condition: float
    """``s_max / s_min`` of ``S`` (inf when rank deficient)."""
    singular_values: tuple[float, ...]
    unidentifiable: tuple[tuple[str, ...], ...]
    """Per blind direction of ``S``, the parameters it mixes (weights > 0.3)."""
    correlated: tuple[tuple[str, str, float], ...]
    """Pairs with ``|correlation| > 0.95``: the data separate them poorly."""

    @property
    def identifiable(self) -> bool:
        return not self.unidentifiable

    def summary(self) -> str:
        text = f"rank {self.rank} of {len(self.singular_values)}, condition {self.condition:.3g}"
        for group in self.unidentifiable:
            text += f"; cannot separate {' + '.join(group)}"
        for a, b, c in self.correlated:
            text += f"; {a} and {b} correlated {c:+.3f}"
        return text


def identifiability(names, fisher: np.ndarray, correlation: np.ndarray) -> Identifiability:
    eigenvalues, vectors = np.linalg.eigh(fisher)
    eigenvalues = np.clip(eigenvalues, 0.0, None)[::-1]
    vectors = vectors[:, ::-1]
    singular = np.sqrt(eigenvalues)
    largest = singular[0] if singular.size and singular[0] > 0 else 1.0
    rank = int(np.sum(singular > RANK_TOLERANCE * largest))
    condition = float(singular[0] / singular[-1]) if singular[-1] > 0 else float("inf")
    blind = []
    for k in range(rank, len(names)):
        weights = np.abs(vectors[:, k])
        blind.append(tuple(names[j] for j in np.flatnonzero(weights > 0.3)))
    pairs = []
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            if abs(correlation[i, j]) > CORRELATION_LIMIT:
                pairs.append((names[i], names[j], float(correlation[i, j])))
    return Identifiability(rank, condition, tuple(map(float, singular)), tuple(blind), tuple(pairs))


@dataclass(frozen=True)
class IdentificationResult:
    """A fitted vehicle with its uncertainty (Gauss-Newton covariance at the optimum)."""

    names: tuple[str, ...]
    """The fitted parameters (see :mod:`rotoropt.identification`)."""
    value: np.ndarray
    """(m,) fitted values, SI units."""
    nominal: np.ndarray
    """(m,) the starting (file) values."""
    std_error: np.ndarray
    """(m,) standard errors, SI units (inf where the data cannot see a parameter), from the
    robust sandwich ``F^-1 B F^-1`` of the Gauss-Newton information ``F``, ``B`` the
    Newey-West covariance of the segments' scores plus the priors' information (see
    :mod:`rotoropt.identification._fit`): equal to the plain Gauss-Newton errors for white
    residuals, wider where unmodelled turbulence correlates them. A parameter only its
    prior informs keeps the prior's standard deviation. Noise and correlation, not bias:
    see docs/identification.md for what a 100 Hz log cannot carry."""
    correlation: np.ndarray
    """(m, m) correlation matrix of the estimates."""
    identifiability: Identifiability
    signal_names: tuple[str, ...]
    """Names of the fitted signals (columns of :attr:`residual`)."""
    time: np.ndarray
    """(N,) s, the samples that entered the fit."""
    residual: np.ndarray
    """(N, ny) logged minus predicted, NaN where a signal was not logged."""
    sigma: np.ndarray
    """(ny,) residual standard deviation per signal (NaN where not logged)."""
    vehicle: Vehicle | None
    """The identified vehicle (``None`` if the values make no valid one: see
    :attr:`vehicle_problem`)."""
    vehicle_problem: str = ""
    success: bool = True
    message: str = ""
    iterations: int = 0
    passes: int = 1
    """Levenberg-Marquardt solves (the weights are re-estimated from the residuals between
    passes)."""
    log_source: str = ""
    segment_samples: int = 0
    gauss_newton_std_error: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """(m,) the plain Gauss-Newton standard errors ``sqrt(diag(F^-1))``, for comparison."""
    at_bound: tuple[str, ...] = ()
    """The fitted parameters that ended on a bound (their intervals then mean little: the
    data pull them beyond it, so the bound, not the data, sets the value)."""

    def interval(self, level: float = 0.95) -> np.ndarray:
        """(m, 2) normal-approximation confidence intervals; 95 % by default."""
        from scipy.stats import norm

        if not 0 < level < 1:
            raise ValueError(f"level = {level!r}: must be between 0 and 1")
        half = norm.ppf(0.5 + level / 2) * self.std_error
        return np.column_stack([self.value - half, self.value + half])

    def relative_interval(self) -> np.ndarray:
        """(m,) half-width of the 95 % interval as a fraction of the value."""
        return Z95 * self.std_error / np.abs(self.value)

    @property
    def rms(self) -> dict[str, float]:
        """RMS residual per logged signal (SI units)."""
        return {
            name: float(np.sqrt(np.nanmean(self.residual[:, k] ** 2)))
            for k, name in enumerate(self.signal_names)
            if np.any(np.isfinite(self.residual[:, k]))
        }

    def to_dict(self) -> dict:
        """Everything as JSON-ready Python values (the CLI's ``--json``)."""
        interval = self.interval()
        return {
            "success": self.success,
            "message": self.message,
            "log": self.log_source,
            "parameters": {
                name: {
                    "value": float(self.value[j]),
                    "nominal": float(self.nominal[j]),
                    "std_error": _finite(self.std_error[j]),
                    "gauss_newton_std_error": _finite(self.gauss_newton_std_error[j]),
                    "ci95": [_finite(interval[j, 0]), _finite(interval[j, 1])],
                }
                for j, name in enumerate(self.names)
            },
            "correlation": [[_finite(c) for c in row] for row in self.correlation],
            "identifiability": {
                "rank": self.identifiability.rank,
                "condition": _finite(self.identifiability.condition),
                "singular_values": list(self.identifiability.singular_values),
                "unidentifiable": [list(g) for g in self.identifiability.unidentifiable],
                "correlated": [list(p) for p in self.identifiability.correlated],
            },
            "residual_rms": self.rms,
            "iterations": self.iterations,
            "passes": self.passes,
            "samples": int(self.time.size),
            "vehicle_problem": self.vehicle_problem,
            "at_bound": list(self.at_bound),
        }

    def _comment(self) -> str:
        """The fit, as the comment lines of the identified vehicle's file."""
        if self.vehicle is None:
            raise ValueError(f"no identified vehicle to write: {self.vehicle_problem}")
        lines = [f"Identified by rotoropt from {self.log_source}", "Fitted (95 % intervals):"]
        for j, name in enumerate(self.names):
            lines.append(
                f"  {name} = {self.value[j]:.6g} +- {Z95 * self.std_error[j]:.3g} "
                f"(was {self.nominal[j]:.6g})"
            )
        lines.append(f"Identifiability: {self.identifiability.summary()}")
        if self.at_bound:
            lines.append(f"On a bound (set by it, not by the data): {', '.join(self.at_bound)}")
        lines.append("Every other value is the starting vehicle's.")
        return "\n".join(lines)

    def vehicle_toml(self) -> str:
        """The identified vehicle as a vehicle file, the fit recorded in its comments."""
        from rotoropt.vehicle import vehicle_toml

        return vehicle_toml(self.vehicle, comment=self._comment())

    def save(self, path: str | Path) -> Path:
        """Write :meth:`vehicle_toml` to ``path`` atomically
        (:func:`rotoropt.vehicle.save_vehicle`)."""
        from rotoropt.vehicle import save_vehicle

        return save_vehicle(self.vehicle, path, comment=self._comment())

    def plot(self, path: str | Path | None = None):
        """Residuals per signal over time; saved when ``path`` is given."""
        from ._plot import plot_residuals

        return plot_residuals(self, path=path)


def _finite(value) -> float | None:
    value = float(value)
    return value if np.isfinite(value) else None
