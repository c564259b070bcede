""":func:`identify`: fit a vehicle's parameters to a flight log (see :mod:`._fit`)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from rotoropt.errors import VehicleError
from rotoropt.model._model import Model
from rotoropt.model._resolve import as_vehicle
from rotoropt.physics._rigid_body import N_BODY_STATES

from ._apply import check_fittable, vehicle_with
from ._fit import information, initial_nodes, score_covariance, solve
from ._log import FlightLog
from ._result import IdentificationResult, identifiability
from ._shooting import Shooting, shooting
from ._unknowns import Unknowns, unknowns

__all__ = ["DEFAULT_SIGMA", "identify", "prepare"]

#: Starting weights (standard deviations) per state group: position m, body velocity
#: m/s, attitude rad, rates rad/s; rotor speeds get 1 % of the hover speed. They set only
#: the first pass: later passes weight each signal by its own residual spread.
DEFAULT_SIGMA = (0.01, 0.02, 0.005, 0.01)
_MOTOR_FIELDS = ("k_e", "resistance", "k_df")
# Re-estimate the weights until no signal's residual spread is off by more than this.
_WEIGHT_RATIO = 1.5
_MAX_PASSES = 4


def _as_log(log) -> FlightLog:
    if isinstance(log, FlightLog):
        return log
    from rotoropt.sim._results import FlightResult

    if isinstance(log, FlightResult):
        from ._readers import log_from_flight

        return log_from_flight(log)
    if isinstance(log, str | Path):
        from ._readers import read_log

        return read_log(log)
    raise ValueError(
        f"log = {log!r}: expected a FlightLog, a FlightResult or the path of a log file "
        "(rotoropt CSV, mapped CSV with its .toml, or PX4 .ulg)"
    )


def _uses_motors(fit_unknowns: Unknowns, log: FlightLog, motors: bool | None) -> bool:
    wants = any(e.split("[")[0] in _MOTOR_FIELDS for g in fit_unknowns.entries for e in g)
    if motors is None:
        motors = log.rotor_speed is None or wants
    if motors and log.voltage is None:
        raise ValueError(
            f"{log.source}: no motor voltages logged; the motor model"
            + (" and the motor constants need them" if wants else " needs them")
        )
    if not motors and wants:
        raise ValueError("motors=False: the motor constants can only be fitted with motors=True")
    return bool(motors)


def _named(value: dict | None, names: tuple[str, ...], what: str) -> dict:
    value = dict(value or {})
    for key in value:
        if key not in names:
            raise ValueError(f"{what}: {key!r} is not a fitted parameter; fitted are {names}")
    return value


def prepare(vehicle, log, fit, *, model, motors, segment, continuity=False, compiled=None):
    """The model, log, unknowns and shooting segments of a fit (checked, nothing solved)."""
    log = _as_log(log)
    if model is None:
        model = Model(as_vehicle(vehicle))
    elif not isinstance(model, Model):
        raise ValueError(f"model = {model!r}: expected a rotoropt Model or None")
    if log.n_rotors != model.n_rotors:
        raise ValueError(
            f"{log.source}: the log has {log.n_rotors} rotors, {model.vehicle.name} has "
            f"{model.n_rotors}"
        )
    ideal = tuple(r.motor.k_tau is None for r in model.vehicle.rotors)
    fitted = unknowns(model.parameters, fit, ideal_bldc=ideal)
    check_fittable(model.vehicle, [e for g in fitted.entries for e in g])
    motors = _uses_motors(fitted, log, motors)
    if not (isinstance(segment, int | float) and math.isfinite(segment) and segment > 0):
        raise ValueError(f"segment = {segment!r}: must be a positive time in seconds")
    samples = log.time.size if continuity else max(2, int(round(segment / log.dt)))
    shots = shooting(model, log, fitted, samples=samples, motors=motors, compiled=compiled)
    return model, log, fitted, shots


def _sigma0(model: Model, shots: Shooting, sigma) -> np.ndarray:
    from rotoropt.analysis._allocation import hover_rotor_speeds

    nx = shots.data.shape[1]
    base = np.repeat(DEFAULT_SIGMA, 3)
    if shots.motors:
        base = np.concatenate([base, 0.01 * hover_rotor_speeds(model)])
    base = np.concatenate([base, np.ones(3)])  # the wind: never logged, never weighted
    if sigma is None:
        return base
    given = np.asarray(sigma, dtype=float).ravel()
    if given.shape != (nx - 3,) or not np.all(given > 0):
        raise ValueError(f"sigma = {sigma!r}: expected {nx - 3} positive standard deviations")
    return np.concatenate([given, np.ones(3)])


def _residual_sigma(shots: Shooting, predicted: np.ndarray, floor: np.ndarray) -> np.ndarray:
    r = (shots.data - predicted) * shots.mask
    count = shots.mask.sum(axis=0)
    spread = np.sqrt((r**2).sum(axis=0) / np.maximum(count, 1))
    return np.maximum(spread, floor)


def identify(
    vehicle,
    log,
    fit=("k_thrust", "k_torque", "inertia"),
    *,
    model: Model | None = None,
    motors: bool | None = None,
    segment: float = 0.25,
    sigma=None,
    priors: dict | None = None,
    bounds: dict | None = None,
    continuity: bool = False,
    max_iter: int = 100,
    compiled: bool | None = None,
) -> IdentificationResult:
    """Fit parameters of ``vehicle`` to a flight log by multiple-shooting least squares.

    The model's parametric dynamics are stepped (RK4 at the log's sample interval) over
    short segments, each from its own free initial state, and the weighted difference
    from the logged signals is minimised by Levenberg-Marquardt on exact Jacobians
    (:mod:`rotoropt.identification._fit`).

    Parameters
    ----------
    vehicle : Vehicle, preset name or vehicle file path
        The starting values; every parameter not in ``fit`` is known and stays fixed.
    log : FlightLog, FlightResult or path
        rotoropt CSV (``fly --csv``), a CSV with a column-mapping ``.toml`` next to it
        (or the mapping file itself), or a PX4 ``.ulg`` (extra ``ulog``).
    fit : sequence of str or comma-separated str
        The unknowns (:data:`rotoropt.identification.FITTABLE`): ``k_thrust``,
        ``k_torque``, ``inertia``, ``inertia_products``, ``mass``, ``drag``,
        ``rotor_drag``, ``k_e``, ``resistance``, ``k_df``, ``rotor_inertia``; per-rotor
        names are shared by all rotors, ``NAME[i]`` is rotor ``i`` alone (0-based),
        ``NAME[:]`` every rotor separately.
    model : Model, optional
        The model to fit (``Model(vehicle, rotor_inertia=False)`` for a log from a
        simulator without rotor inertia); built from ``vehicle`` by default.
    motors : bool, optional
        Drive the rotors through the motor model by the logged voltages (rotor speeds
        become states; logged speeds are then compared with them); default: when the
        log has no rotor speeds or ``fit`` has motor constants. Otherwise the logged
        rotor speeds (interval means, with their variances and instants when the log
        holds them, see :class:`FlightLog`) are the inputs. A speed
        loop faster than the log makes the voltage vary inside each interval, and its
        mean then misstates the motor's response: fit motor constants from logs at a
        rate well above the speed loop's bandwidth.
    segment : float, s
        Length of a shooting segment (0.25 s).
    sigma : (ny,) array, optional
        Standard deviations of the logged signals for the first pass (12 states, then
        the rotor speeds with ``motors``); later passes use the residuals' own spread.
    priors : dict name -> (mean, std), optional
        Gaussian priors (SI units) on fitted parameters.
    bounds : dict name -> (lower, upper), optional
        Default: ``>= 0`` for every magnitude, free for products of inertia.
    continuity : bool
        Join the segments into one trajectory (Bock's multiple shooting); for logs
        without unmeasured disturbances.
    max_iter : int
        Levenberg-Marquardt iterations per pass.
    compiled : bool, optional
        Compile the model's step Jacobian to C (``None``: when a compiler is present,
        cached in ``~/.cache/rotoropt``); ``False``: CasADi's virtual machine.

    Returns
    -------
    IdentificationResult

    Raises
    ------
    ValueError
        Bad input (unknown parameter name, log without rotor inputs, wrong rotor
        count, ...), before any work starts.
    """
    model, log, fitted, shots = prepare(
        vehicle,
        log,
        fit,
        model=model,
        motors=motors,
        segment=segment,
        continuity=continuity,
        compiled=compiled,
    )
    limits = _limits(fitted, priors, bounds)
    sigma = _sigma0(model, shots, sigma)
    result, sigma, passes, iterations = _weighted_fit(model, shots, fitted, limits, sigma, max_iter)
    fisher, scores = information(
        shots, fitted, result.nodes, result.theta, sigma, limits["prior_std"]
    )
    return _result(
        model, log, fitted, shots, result, (fisher, scores, limits), sigma, passes, iterations
    )


def _limits(fitted: Unknowns, priors: dict | None, bounds: dict | None) -> dict:
    """Checked priors (mean, std: inf without a prior) and bounds, arrays in ``fitted``'s
    order."""
    names = fitted.names
    priors = _named(priors, names, "priors")
    bounds = _named(bounds, names, "bounds")
    prior_mean = np.array([priors.get(n, (0.0, np.inf))[0] for n in names], dtype=float)
    prior_std = np.array([priors.get(n, (0.0, np.inf))[1] for n in names], dtype=float)
    if np.any(prior_std <= 0) or not np.all(np.isfinite(prior_mean)):
        raise ValueError(
            f"priors = {priors!r}: each must be (mean, std) with a finite mean and std > 0"
        )
    lower = np.array([bounds.get(n, (fitted.lower[j], 0))[0] for j, n in enumerate(names)])
    upper = np.array([bounds.get(n, (0, fitted.upper[j]))[1] for j, n in enumerate(names)])
    if np.any(lower >= upper) or np.any((fitted.nominal < lower) | (fitted.nominal > upper)):
        raise ValueError(
            f"bounds = {bounds!r}: each must be (lower, upper) with lower < upper around the "
            f"starting values {dict(zip(names, fitted.nominal.tolist(), strict=True))}"
        )
    return {"prior_mean": prior_mean, "prior_std": prior_std, "lower": lower, "upper": upper}


def _weighted_fit(model, shots, fitted, limits, sigma, max_iter):
    """Levenberg-Marquardt passes, each signal reweighted by its residual spread, until
    the weights settle; returns the last fit, the weights, passes and iterations."""
    from rotoropt.analysis._allocation import hover_rotor_speeds

    floor = 1e-9 * sigma  # a noiseless synthetic log must not give an infinite weight
    fallback = np.zeros(shots.data.shape[1])
    if shots.motors:
        fallback[N_BODY_STATES:-3] = hover_rotor_speeds(model)
    start = (fitted.nominal, initial_nodes(shots, fitted.nominal / fitted.scale, fallback))
    measured = shots.mask.sum(axis=0) > 0
    passes, iterations = 0, 0
    while True:
        result = solve(shots, fitted, sigma, **limits, start=start, max_iter=max_iter)
        passes += 1
        iterations += result.iterations
        spread = _residual_sigma(shots, result.states, floor)
        ratio = spread[measured] / sigma[measured]
        sigma = np.where(measured, spread, sigma)
        start = (result.theta, result.nodes)
        if np.all(np.abs(np.log(ratio)) < np.log(_WEIGHT_RATIO)) or passes >= _MAX_PASSES:
            return result, sigma, passes, iterations


def score_lags(segments: int) -> int:
    """Segments apart whose scores are still correlated in the Newey-West covariance:
    Newey and West's (1994) rule ``floor(4 (K / 100)^(2/9))`` for ``K`` segments (4 for
    the 240 segments of a 60 s log: 1 s of 0.25 s segments)."""
    return int(math.floor(4.0 * (segments / 100.0) ** (2.0 / 9.0)))


def _covariance(fisher, scores, prior_std, scale):
    """Gauss-Newton standard errors, robust standard errors and the robust covariance
    (m, m) of ``z``; inf where the data do not see a direction."""
    # Jacobi scaling first: a noiseless log weights its signals by 1e9 (the floor), and
    # a direction only a prior informs must not look blind next to them.
    d = np.sqrt(np.clip(np.diag(fisher), 0, None))
    d = np.maximum(d, 1e-7 * max(d.max(), 1e-300))
    eigenvalues, vectors = np.linalg.eigh(fisher / np.outer(d, d))
    keep = eigenvalues > 1e-14 * max(eigenvalues.max(), 1e-300)
    inverse = (vectors[:, keep] / eigenvalues[keep]) @ vectors[:, keep].T / np.outer(d, d)
    gauss_newton = np.sqrt(np.clip(np.diag(inverse), 0, None)) * scale
    # The sandwich F^-1 B F^-1: the Gauss-Newton covariance where the residuals are
    # white, wider where turbulence or model error correlates them. A prior is one more
    # independent observation: its information enters B as it enters F, so a parameter
    # only the prior sees keeps the prior's own standard deviation.
    meat = score_covariance(scores, score_lags(scores.shape[0]))
    has_prior = np.isfinite(prior_std)
    meat[has_prior, has_prior] += (scale[has_prior] / prior_std[has_prior]) ** 2
    cov_z = inverse @ meat @ inverse
    std_z = np.sqrt(np.clip(np.diag(cov_z), 0, None))
    blind = vectors[:, ~keep]
    if blind.size:
        std_z = np.where(np.any(np.abs(blind) > 1e-6, axis=1), np.inf, std_z)
    return gauss_newton, std_z, cov_z


def _at_bound(names, z, limits, scale) -> tuple[str, ...]:
    """The parameters the fit left on a bound (to 1e-9 of the value's scale)."""
    lower, upper = limits["lower"] / scale, limits["upper"] / scale
    hit = (np.abs(z - lower) <= 1e-9 * np.maximum(1.0, np.abs(z))) | (
        np.abs(z - upper) <= 1e-9 * np.maximum(1.0, np.abs(z))
    )
    return tuple(n for n, h in zip(names, hit, strict=True) if h)


def _result(model, log, fitted, shots, fit, information, sigma, passes, iterations):
    names = fitted.names
    fisher, scores, limits = information
    gauss_newton, std_z, cov_z = _covariance(fisher, scores, limits["prior_std"], fitted.scale)
    with np.errstate(invalid="ignore", divide="ignore"):
        correlation = cov_z / np.outer(std_z, std_z)
    correlation = np.where(np.isfinite(correlation), correlation, 0.0)
    np.fill_diagonal(correlation, 1.0)
    # The report is about the data: a parameter only its prior informs is still named.
    prior_std = limits["prior_std"]
    has_prior = np.isfinite(prior_std)
    data_only = fisher.copy()
    data_only[has_prior, has_prior] -= (fitted.scale[has_prior] / prior_std[has_prior]) ** 2
    report = identifiability(names, data_only, correlation)
    values = {}
    for j, entries in enumerate(fitted.entries):
        for entry in entries:
            k = model.parameters.index(entry)
            values[entry] = fitted.matrix[k, j] * fit.theta[j]
    try:
        vehicle, problem = vehicle_with(model.vehicle, values), ""
        citation = f"identified from {log.source} by rotoropt; start: " + (
            model.vehicle.citation or model.vehicle.source
        )
        vehicle = vehicle.replace(citation=citation, source=f"identified:{log.source}")
    except VehicleError as error:
        vehicle, problem = None, str(error)
    residual = np.where(shots.mask > 0, shots.data - fit.states, np.nan)
    return IdentificationResult(
        names=names,
        value=fit.theta,
        nominal=fitted.nominal,
        std_error=std_z * fitted.scale,
        correlation=correlation,
        identifiability=report,
        signal_names=shots.signal_names,
        time=shots.time,
        residual=residual,
        sigma=np.where(shots.mask.sum(axis=0) > 0, sigma, np.nan),
        vehicle=vehicle,
        vehicle_problem=problem,
        success=fit.success,
        message=fit.message,
        iterations=iterations,
        passes=passes,
        log_source=log.source,
        segment_samples=shots.samples,
        gauss_newton_std_error=gauss_newton,
        at_bound=_at_bound(names, fit.theta / fitted.scale, limits, fitted.scale),
    )
