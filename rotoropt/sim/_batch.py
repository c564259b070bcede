"""Many PID flights at once: ``ClosedLoop.period`` iterated with ``mapaccum`` and mapped
over the flights with CasADi ``map`` (threads), compiled when a compiler is present."""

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


def _as_list(value, name: str) -> list:
    if isinstance(value, list | tuple) and not (
        name == "parameters" or (name == "vehicles" and isinstance(value, str))
    ):
        return list(value)
    return [value]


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
    from rotoropt.model._simulate import first_bad_row
    from rotoropt.sim._setup import (
        CHUNK_SECONDS,
        evaluation_guard,
        initial_controller_state,
        initial_state,
        loop_for,
        model_default_gains,
        raise_diverged,
        resolve_model,
        runner,
        start_row,
    )

    if not (duration > 0 and math.isfinite(duration)):
        raise ValueError(f"duration = {duration!r}: must be a positive time in seconds")
    if on_divergence not in ("raise", "nan"):
        raise ValueError(f"on_divergence = {on_divergence!r}: use 'raise' or 'nan'")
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
    models_by_id: dict[int, object] = {}
    models = []
    for v in lists["vehicles"]:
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

    def pick(items, b):
        return items[b] if len(items) > 1 else items[0]

    # Flights share models and references: sample and start each once.
    ref_samples: dict[int, np.ndarray] = {}
    initial: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
    gain_list = [
        pick(lists["gains"], b)
        if pick(lists["gains"], b) is not None
        else model_default_gains(pick(models, b), dt)
        for b in range(count)
    ]
    rates = {(g.outer_rate, g.inner_rate) for g in gain_list}
    if len(rates) > 1:
        raise ValueError(f"fly_batch: all gains must share the loop rates, got {sorted(rates)}")
    loop = loop_for(first, gain_list[0], dt, motors, log=False, integrator=integrator)
    periods = max(1, int(round(duration / loop.period_time)))
    k_steps, steps = loop.steps, periods * loop.steps
    time = np.arange(steps + 1) * dt
    starts = np.arange(periods) * k_steps
    inner = np.arange(loop.inner_per_outer) * loop.steps_per_inner
    noise_rows = (starts[:, None] + inner[None, :]).ravel()
    if plant_params is not None and plant_params.shape[1] != first.parameters.values.size:
        raise ValueError(
            f"parameters rows have {plant_params.shape[1]} entries; {first.vehicle.name} has "
            f"{first.parameters.values.size} (Model.parameters.names)"
        )

    x, xc, inputs, refs = [], [], {k: [] for k in ("ref", "p", "wind", "health", "noise")}, []
    for b in range(count):
        model, reference = pick(models, b), pick(lists["references"], b)
        layout = model.parameters
        if plant_params is not None:
            row = plant_params[b] if len(plant_params) > 1 else plant_params[0]
            layout = dataclasses.replace(layout, values=row)
        if id(reference) not in ref_samples:
            ref_samples[id(reference)] = np.asarray(reference.sample(time).as_array(), float)
        ref = ref_samples[id(reference)]
        dist = (pick(lists["disturbances"], b) or Disturbances()).sample(time[:-1], layout)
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
        refs.append(ref[np.append(starts, steps)])
        inputs["ref"].append(ref[starts].T)
        inputs["p"].append(dist.parameters[starts].T)
        inputs["wind"].append(dist.wind.reshape(periods, 3 * k_steps).T)
        inputs["health"].append(dist.rotor_health[starts].T)
        inputs["noise"].append(
            dist.noise[noise_rows].reshape(periods, N_BODY_STATES * loop.inner_per_outer).T
        )
    blocks = {k: np.stack(v, axis=1) for k, v in inputs.items()}  # (rows, count, periods)

    period = runner(loop, "period", lambda: loop.period, compiled)
    chunk = max(1, min(int(round(CHUNK_SECONDS / loop.period_time)), CHUNK_COLUMNS // count))
    states = [np.array(x).T]
    totals_hist = [np.zeros((2, count))]
    x_now, xc_now, tot_now = np.array(x).T, np.array(xc).T, np.zeros((2, count))
    x0, xc0, dead = x_now.copy(), xc_now.copy(), np.zeros(count, dtype=bool)
    g_all = np.array([g.vector() for g in gain_list]).T
    pc_all = np.array([pick(models, b).parameters.values for b in range(count)]).T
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
        # Flight-major rows: the first bad row belongs to the lowest-numbered bad flight.
        rows, offset = xs.transpose(1, 2, 0).reshape(count * n_per, -1), 0
        while (bad := first_bad_row(rows[offset:])) is not None:
            b, k = divmod(offset + bad[0], n_per)
            if on_divergence == "raise":
                history = np.vstack([x_now[:, b], xs[:, b, :].T])
                t = (start + np.arange(n_per + 1)) * loop.period_time
                name = f"{pick(models, b).vehicle.name} (flight {b})"
                raise_diverged(name, t, history, k + 1, bad[1])
            dead[b] = True
            xs[:, b, k:], tots[:, b, k:] = np.nan, np.nan
            offset = (b + 1) * n_per
        states.append(xs)
        totals_hist.append(tots)
        x_now, xc_now, tot_now = xs[:, :, -1].copy(), xcs[:, :, -1].copy(), tots[:, :, -1].copy()
        x_now[:, dead], xc_now[:, dead], tot_now[:, dead] = x0[:, dead], xc0[:, dead], 0.0
    state = np.concatenate([states[0][:, :, None], *states[1:]], axis=2)
    totals = np.concatenate([totals_hist[0][:, :, None], *totals_hist[1:]], axis=2)
    return BatchResult(
        time=np.arange(periods + 1) * loop.period_time,
        state=np.transpose(state, (1, 2, 0)),
        state_names=first.motor_state_names if motors else first.state_names,
        reference=np.array(refs),
        energy=totals[0],
        saturated_time=totals[1],
        step_from=tuple(
            getattr(pick(lists["references"], b), "step_from", None) for b in range(count)
        ),
        step_to=tuple(getattr(pick(lists["references"], b), "step_to", None) for b in range(count)),
    )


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
