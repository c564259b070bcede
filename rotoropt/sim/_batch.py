"""Many PID flights at once: ``ClosedLoop.period`` iterated with ``mapaccum`` and mapped
over the flights with CasADi ``map`` (threads), compiled when a compiler is present.

:func:`fly_batch` runs in four steps, each its own function: broadcast and check the
arguments (:func:`_flights`), lay out the batch's time grid on the loop (:class:`_Grid`),
sample every flight's inputs into per-period blocks (:func:`_inputs`), and fly the
blocks chunk by chunk (:func:`_fly_chunks`, with :func:`_mark_diverged` for the flights
that diverge).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import casadi as ca
import numpy as np

from rotoropt._util.fast_call import BoundFunction
from rotoropt.analysis._allocation import hover_rotor_speeds
from rotoropt.disturbances._models import Disturbances
from rotoropt.physics._rigid_body import N_BODY_STATES
from rotoropt.pid._gains import PidGains
from rotoropt.sim._results import BatchResult

__all__ = ["CHUNK_COLUMNS", "batched_function", "fly_batch"]

CHUNK_COLUMNS = 20_000
"""Flight-periods per call at most: bounds the buffers (about 2 kB per flight-period) to
tens of MB however many flights, at no cost in speed (docs/closed-loop.md)."""

_INPUTS = ("ref", "p", "wind", "health", "noise")
"""The per-period inputs of the loop's ``period`` Function that vary along a flight."""


def _as_list(value, name: str) -> list:
    if isinstance(value, list | tuple) and not (
        name == "parameters" or (name == "vehicles" and isinstance(value, str))
    ):
        return list(value)
    return [value]


def _pick(items: list, b: int):
    """Flight ``b``'s entry of a per-flight list, or the shared single entry."""
    return items[b] if len(items) > 1 else items[0]


@dataclasses.dataclass(frozen=True)
class _Flights:
    """The batch's arguments, one entry per flight or a single shared one."""

    count: int
    models: list
    references: list
    gains: list
    """One :class:`PidGains` per flight (defaults filled in)."""
    disturbances: list
    plant_params: np.ndarray | None
    """(1 or count, n_p) plant parameter rows, or ``None`` (the models' own)."""

    @property
    def first(self):
        """The model whose equations serve the whole batch."""
        return self.models[0]


def _flights(vehicles, references, gains, disturbances, parameters, dt: float) -> _Flights:
    """Broadcast the arguments over the flights and check that they agree."""
    from rotoropt.sim._setup import model_default_gains

    lists = {
        "vehicles": _as_list(vehicles, "vehicles"),
        "references": _as_list(references, "references"),
        "gains": _as_list(gains, "gains"),
        "disturbances": _as_list(disturbances, "disturbances"),
    }
    plant_params = None if parameters is None else np.atleast_2d(np.asarray(parameters, float))
    sizes = {len(v) for v in lists.values() if len(v) > 1}
    if plant_params is not None and plant_params.shape[0] > 1:
        sizes.add(plant_params.shape[0])
    if len(sizes) > 1:
        raise ValueError(f"list arguments disagree in length: {sorted(sizes)} flights")
    count = sizes.pop() if sizes else 1
    models = _models(lists["vehicles"])
    gain_list = [
        _pick(lists["gains"], b)
        if _pick(lists["gains"], b) is not None
        else model_default_gains(_pick(models, b), dt)
        for b in range(count)
    ]
    rates = {(g.outer_rate, g.inner_rate) for g in gain_list}
    if len(rates) > 1:
        raise ValueError(f"fly_batch: all gains must share the loop rates, got {sorted(rates)}")
    n_p = models[0].parameters.values.size
    if plant_params is not None and plant_params.shape[1] != n_p:
        raise ValueError(
            f"parameters rows have {plant_params.shape[1]} entries; {models[0].vehicle.name} "
            f"has {n_p} (Model.parameters.names)"
        )
    return _Flights(
        count, models, lists["references"], gain_list, lists["disturbances"], plant_params
    )


def _models(vehicles: list) -> list:
    """The vehicles' Models (each distinct object resolved once), all of one structure."""
    from rotoropt.sim._setup import resolve_model

    models_by_id: dict[int, object] = {}
    models = []
    for v in vehicles:
        if id(v) not in models_by_id:
            models_by_id[id(v)] = resolve_model(v)
        models.append(models_by_id[id(v)])
    first = models[0]
    for m in models[1:]:
        if (m.n_rotors, m.spin, m.symbol, m.parameters.names, m.rotor_inertia) != (
            first.n_rotors,
            first.spin,
            first.symbol,
            first.parameters.names,
            first.rotor_inertia,
        ):
            # One closed loop (the first model's equations) serves the whole batch.
            raise ValueError(
                f"fly_batch: {m.vehicle.name} differs in structure (rotor count, spins, "
                f"propeller model or rotor inertia) from {first.vehicle.name}; batch such "
                "vehicles separately"
            )
    return models


@dataclasses.dataclass(frozen=True)
class _Grid:
    """The batch's time grid on the closed loop: ``periods`` outer periods of ``steps``."""

    loop: object
    periods: int
    time: np.ndarray
    """(periods * loop.steps + 1,) s, every physics step."""
    starts: np.ndarray
    """(periods,) the physics step at which each outer period starts."""
    noise_rows: np.ndarray
    """The physics steps of the inner updates (where the noise is read)."""

    @classmethod
    def on(cls, loop, duration: float, dt: float) -> _Grid:
        periods = max(1, int(round(duration / loop.period_time)))
        steps = periods * loop.steps
        starts = np.arange(periods) * loop.steps
        inner = np.arange(loop.inner_per_outer) * loop.steps_per_inner
        noise_rows = (starts[:, None] + inner[None, :]).ravel()
        return cls(loop, periods, np.arange(steps + 1) * dt, starts, noise_rows)


def _inputs(flights: _Flights, grid: _Grid, motors: bool):
    """Every flight's initial states and per-period inputs.

    Returns ``x`` (count, n_x) and ``xc`` (count, n_xc) initial plant and controller
    states, ``blocks`` (input -> (rows, count, periods)) and ``refs`` (count, periods + 1,
    n_ref), the reference at the period boundaries. Flights share models and references:
    each reference is sampled, and each (model, reference) started, once.
    """
    from rotoropt.sim._setup import initial_controller_state, initial_state, start_row

    loop, time, starts, periods = grid.loop, grid.time, grid.starts, grid.periods
    ref_samples: dict[int, np.ndarray] = {}
    initial: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
    x, xc, inputs, refs = [], [], {k: [] for k in _INPUTS}, []
    for b in range(flights.count):
        model, reference = _pick(flights.models, b), _pick(flights.references, b)
        layout = model.parameters
        if flights.plant_params is not None:
            layout = dataclasses.replace(layout, values=_pick(flights.plant_params, b))
        if id(reference) not in ref_samples:
            ref_samples[id(reference)] = np.asarray(reference.sample(time).as_array(), float)
        ref = ref_samples[id(reference)]
        dist = (_pick(flights.disturbances, b) or Disturbances()).sample(time[:-1], layout)
        start_key = (id(model), id(reference))
        if start_key not in initial:
            row0 = start_row(reference, ref[0])
            x_b = initial_state(model, None, row0, motors)
            initial[start_key] = (
                x_b,
                initial_controller_state(loop, x_b, row0, hover_rotor_speeds(model)),
            )
        x.append(initial[start_key][0])
        xc.append(initial[start_key][1])
        refs.append(ref[np.append(starts, periods * loop.steps)])
        inputs["ref"].append(ref[starts].T)
        inputs["p"].append(dist.parameters[starts].T)
        inputs["wind"].append(dist.wind.reshape(periods, 3 * loop.steps).T)
        inputs["health"].append(dist.rotor_health[starts].T)
        inputs["noise"].append(
            dist.noise[grid.noise_rows].reshape(periods, N_BODY_STATES * loop.inner_per_outer).T
        )
    blocks = {k: np.stack(v, axis=1) for k, v in inputs.items()}  # (rows, count, periods)
    return np.array(x), np.array(xc), blocks, np.array(refs)


def fly_batch(
    vehicles,
    references,
    *,
    gains: PidGains | Sequence[PidGains] | None = None,
    disturbances=None,
    parameters=None,
    duration: float,
    dt: float = 1e-3,
    motors: bool = True,
    compiled: bool | None = None,
    threads: int = 2,
    integrator: str = "heun",
    on_divergence: str = "raise",
) -> BatchResult:
    """Fly many PID flights together and return their outer-rate histories.

    Every argument that is a list is one entry per flight; a single value is shared
    by all flights. All vehicles must have the same structure (rotor count, spins,
    propeller models), so that one closed-loop Function serves them all.

    Parameters
    ----------
    vehicles : vehicle or list of vehicles (Vehicle, Model, preset name or path)
        The controller of each flight uses its vehicle's nominal model.
    references : Reference or list of Reference
    gains : PidGains or list, optional
        :func:`default_gains` of each vehicle by default (the rates must agree).
    disturbances : Disturbances or list, optional
    parameters : (B, n_p) array, optional
        Plant parameter vectors (Monte-Carlo dispersions), one row per flight, in the
        layout of ``Model.parameters``; disturbances (mismatch, faults) apply on top.
        The controllers keep the nominal values.
    duration, dt, motors, compiled, integrator
        As for :func:`rotoropt.fly`.
    threads : int
        CasADi ``map`` threads.
    on_divergence : {"raise", "nan"}
        ``"raise"``: a diverging flight stops the batch. ``"nan"``: its samples from the
        first bad one on are NaN (state, energy, saturated time) and the other flights go
        on (a Monte-Carlo sweep counts failures instead of stopping); the diverged flight
        is restarted from its initial state behind the scenes, so that no NaN reaches
        the shared Function.

    Raises
    ------
    SimulationError
        When a flight diverges (``on_divergence="raise"``); the message names the
        flight, the time and the state.
    """
    from rotoropt.sim._setup import loop_for

    if not (duration > 0 and math.isfinite(duration)):
        raise ValueError(f"duration = {duration!r}: must be a positive time in seconds")
    if on_divergence not in ("raise", "nan"):
        raise ValueError(f"on_divergence = {on_divergence!r}: use 'raise' or 'nan'")
    flights = _flights(vehicles, references, gains, disturbances, parameters, dt)
    first = flights.first
    loop = loop_for(first, flights.gains[0], dt, motors, log=False, integrator=integrator)
    grid = _Grid.on(loop, duration, dt)
    x, xc, blocks, refs = _inputs(flights, grid, motors)
    state, totals = _fly_chunks(flights, grid, x.T, xc.T, blocks, compiled, threads, on_divergence)
    count = flights.count
    return BatchResult(
        time=np.arange(grid.periods + 1) * loop.period_time,
        state=np.transpose(state, (1, 2, 0)),
        state_names=first.motor_state_names if motors else first.state_names,
        reference=refs,
        energy=totals[0],
        saturated_time=totals[1],
        step_from=tuple(
            getattr(_pick(flights.references, b), "step_from", None) for b in range(count)
        ),
        step_to=tuple(getattr(_pick(flights.references, b), "step_to", None) for b in range(count)),
    )


def _fly_chunks(flights, grid, x_start, xc_start, blocks, compiled, threads, on_divergence):
    """Fly the batch from ``x_start`` (n_x, count), ``xc_start`` (n_xc, count) through the
    input ``blocks``, at most :data:`CHUNK_COLUMNS` flight-periods per call.

    Returns ``state`` (n_x, count, periods + 1) and ``totals`` (2, count, periods + 1)
    (energy, saturated time), NaN for a diverged flight from its first bad sample on.
    """
    from rotoropt.sim._setup import CHUNK_SECONDS, evaluation_guard, runner

    loop, periods, count, first = grid.loop, grid.periods, flights.count, flights.first
    period = runner(loop, "period", lambda: loop.period, compiled)
    chunk = max(1, min(int(round(CHUNK_SECONDS / loop.period_time)), CHUNK_COLUMNS // count))
    states, totals_hist = [x_start], [np.zeros((2, count))]
    x_now, xc_now, tot_now = x_start, xc_start, np.zeros((2, count))
    x0, xc0, dead = x_now.copy(), xc_now.copy(), np.zeros(count, dtype=bool)
    g_all = np.array([g.vector() for g in flights.gains]).T
    pc_all = np.array([_pick(flights.models, b).parameters.values for b in range(count)]).T
    repeated: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    bound: dict[int, BoundFunction] = {}  # per call: a BoundFunction's buffers are not shared
    for start in range(0, periods, chunk):
        n_per = min(chunk, periods - start)
        if n_per not in bound:
            bound[n_per] = BoundFunction(batched_function(loop, period, n_per, count, threads))
            repeated[n_per] = (np.repeat(g_all, n_per, axis=1), np.repeat(pc_all, n_per, axis=1))
        cols = slice(start, start + n_per)
        # The batch fails as a whole; the message gives the first flight's condition.
        name = f"{first.vehicle.name} (flights 0..{count - 1}; flight 0 shown)"
        wind0 = blocks["wind"][:3, 0, start]
        with evaluation_guard(first, start * loop.period_time, x_now[:, 0], wind0, name):
            out = bound[n_per](
                x_now,
                xc_now,
                tot_now,
                _columns(blocks["ref"], cols),
                repeated[n_per][0],
                _columns(blocks["p"], cols),
                repeated[n_per][1],
                _columns(blocks["wind"], cols),
                _columns(blocks["health"], cols),
                _columns(blocks["noise"], cols),
            )
        xs, xcs, tots = (_split(out[k], count, n_per) for k in range(3))
        xs[:, dead], tots[:, dead] = np.nan, np.nan  # restarted behind the scenes
        _mark_diverged(flights, grid, start, x_now, xs, tots, dead, on_divergence)
        states.append(xs)
        totals_hist.append(tots)
        x_now, xc_now, tot_now = xs[:, :, -1].copy(), xcs[:, :, -1].copy(), tots[:, :, -1].copy()
        x_now[:, dead], xc_now[:, dead], tot_now[:, dead] = x0[:, dead], xc0[:, dead], 0.0
    state = np.concatenate([states[0][:, :, None], *states[1:]], axis=2)
    totals = np.concatenate([totals_hist[0][:, :, None], *totals_hist[1:]], axis=2)
    return state, totals


def _mark_diverged(flights, grid, start, x_now, xs, tots, dead, on_divergence) -> None:
    """Find the flights of a chunk (``xs``: (n_x, count, n_per) from period ``start``)
    that went bad: raise for the first, or make each NaN from its first bad sample on and
    mark it ``dead`` (in place)."""
    from rotoropt.model._simulate import first_bad_row
    from rotoropt.sim._setup import raise_diverged

    count, n_per = xs.shape[1], xs.shape[2]
    # Flight-major rows: the first bad row belongs to the lowest-numbered bad flight.
    rows, offset = xs.transpose(1, 2, 0).reshape(count * n_per, -1), 0
    while (bad := first_bad_row(rows[offset:])) is not None:
        b, k = divmod(offset + bad[0], n_per)
        if on_divergence == "raise":
            history = np.vstack([x_now[:, b], xs[:, b, :].T])
            t = (start + np.arange(n_per + 1)) * grid.loop.period_time
            name = f"{_pick(flights.models, b).vehicle.name} (flight {b})"
            raise_diverged(name, t, history, k + 1, bad[1])
        dead[b] = True
        xs[:, b, k:], tots[:, b, k:] = np.nan, np.nan
        offset = (b + 1) * n_per


def _columns(block: np.ndarray, cols: slice) -> np.ndarray:
    """(rows, count, periods) per-flight inputs -> the chunk's flight-major
    (rows, count * n_per) columns, as :func:`batched_function` reads them."""
    return block[:, :, cols].reshape(block.shape[0], -1)


def _split(matrix, count: int, periods: int) -> np.ndarray:
    """(rows, count * periods) flight-major output -> (rows, count, periods), a copy."""
    a = np.array(matrix, dtype=float)
    return a.reshape(a.shape[0], count, periods)


def batched_function(
    loop, period: ca.Function, periods: int, count: int, threads: int
) -> ca.Function:
    """``periods`` periods of one flight (``mapaccum``), mapped over ``count`` flights.

    Inputs and outputs are flight-major: column ``b * periods + k`` is flight ``b`` at
    period ``k`` (the accumulated inputs, x, xc and totals, have one column per flight).
    Mapping the time loop, rather than iterating a mapped period, keeps each flight's
    state in cache and builds in a fraction of a second for thousands of flights.
    """

    def build():
        run = period.mapaccum(f"{period.name()}_x{periods}", periods, 3)
        if count > 1:
            run = run.map(count, "thread", threads) if threads > 1 else run.map(count)
        return run

    return loop.derived(("batched", period, periods, count, threads), build)
