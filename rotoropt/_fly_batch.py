"""Many PID flights at once: ``ClosedLoop.period`` iterated with ``mapaccum`` and mapped
over the flights with CasADi ``map`` (threads), compiled when a compiler is present."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import casadi as ca
import numpy as np

from ._allocation import hover_rotor_speeds
from ._fast_call import BoundFunction
from ._flight_result import BatchResult
from ._gains import PidGains, default_gains

__all__ = ["fly_batch"]

_CHUNK_SECONDS = 1.0
_CHUNK_COLUMNS = 20_000
"""Flight-periods per call at most: bounds the buffers (about 2 kB per flight-period)
to tens of MB however many flights; the speed barely depends on it (measured from 2 to
100 periods per call for 1,000 flights)."""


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

    Raises
    ------
    SimulationError
        When a flight diverges; the message names the flight, the time and the state.
    """
    from ._fly import (
        initial_controller_state,
        initial_state,
        loop_for,
        raise_diverged,
        resolve_model,
        runner,
        sample_inputs,
        start_row,
    )
    from ._simulate import first_bad_row

    if not (duration > 0 and math.isfinite(duration)):
        raise ValueError(f"duration = {duration!r}: must be a positive time in seconds")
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
        if (m.n_rotors, m.spin, m.symbol, m.parameters.names) != (
            first.n_rotors,
            first.spin,
            first.symbol,
            first.parameters.names,
        ):
            raise ValueError(
                f"fly_batch: {m.vehicle.name} differs in structure (rotor count, spins or "
                f"propeller model) from {first.vehicle.name}; batch such vehicles separately"
            )

    def pick(items, b):
        return items[b] if len(items) > 1 else items[0]

    gain_list = []
    for b in range(count):
        g = pick(lists["gains"], b)
        gain_list.append(g if g is not None else default_gains(pick(models, b), dt=dt))
    rates = {(g.outer_rate, g.inner_rate) for g in gain_list}
    if len(rates) > 1:
        raise ValueError(f"fly_batch: all gains must share the loop rates, got {sorted(rates)}")
    loop = loop_for(first, gain_list[0], dt, motors, log=False, tableau=integrator)
    periods = max(1, int(round(duration / loop.period_time)))
    k_steps, steps = loop.steps, periods * loop.steps
    starts = np.arange(periods) * k_steps
    inner = np.arange(loop.inner_per_outer) * loop.steps_per_inner
    noise_rows = (starts[:, None] + inner[None, :]).ravel()

    x, xc, inputs, refs = [], [], {k: [] for k in ("ref", "p", "wind", "health", "noise")}, []
    gains_cols, pc_cols = [], []
    for b in range(count):
        model, reference = pick(models, b), pick(lists["references"], b)
        layout = model.parameters
        if plant_params is not None:
            row = pick(list(plant_params), b)
            if row.shape != layout.values.shape:
                raise ValueError(
                    f"parameters rows have {row.size} entries; {model.vehicle.name} has "
                    f"{layout.values.size} (Model.parameters.names)"
                )
            layout = dataclasses.replace(layout, values=row)
        time, ref, dist = _sample(
            model, reference, pick(lists["disturbances"], b), steps, dt, layout, sample_inputs
        )
        row0 = start_row(reference, ref[0])
        x_b = initial_state(model, None, row0, motors)
        x.append(x_b)
        xc.append(initial_controller_state(loop, x_b, row0, hover_rotor_speeds(model)))
        refs.append(ref[np.append(starts, steps)])
        inputs["ref"].append(ref[starts].T)
        inputs["p"].append(dist.parameters[starts].T)
        inputs["wind"].append(dist.wind.reshape(periods, 3 * k_steps).T)
        inputs["health"].append(dist.rotor_health[starts].T)
        inputs["noise"].append(dist.noise[noise_rows].reshape(periods, 12 * loop.inner_per_outer).T)
        gains_cols.append(gain_list[b].vector())
        pc_cols.append(model.parameters.values)

    period = runner(loop, "period", lambda: loop.period, compiled)
    chunk = max(1, min(int(round(_CHUNK_SECONDS / loop.period_time)), _CHUNK_COLUMNS // count))
    states = [np.array(x).T]
    totals_hist = [np.zeros((2, count))]
    x_now, xc_now, tot_now = np.array(x).T, np.array(xc).T, np.zeros((2, count))
    g_all, pc_all = np.array(gains_cols).T, np.array(pc_cols).T
    bound: dict[int, BoundFunction] = {}  # per call: a BoundFunction's buffers are not shared
    for start in range(0, periods, chunk):
        n_per = min(chunk, periods - start)
        if n_per not in bound:
            bound[n_per] = BoundFunction(_batched(loop, period, n_per, count, threads))
        cols = slice(start, start + n_per)
        out = bound[n_per](
            x_now,
            xc_now,
            tot_now,
            _stack(inputs["ref"], cols),
            g_all,
            _stack(inputs["p"], cols),
            pc_all,
            _stack(inputs["wind"], cols),
            _stack(inputs["health"], cols),
            _stack(inputs["noise"], cols),
        )
        xs, xcs, tots = (_split(out[k], count, n_per) for k in range(3))
        for b in range(count):
            bad = first_bad_row(xs[:, b, :].T)
            if bad is not None:
                history = np.vstack([x_now[:, b], xs[:, b, :].T])
                t = (start + np.arange(n_per + 1)) * loop.period_time
                name = f"{pick(models, b).vehicle.name} (flight {b})"
                raise_diverged(name, t, history, bad[0] + 1, bad[1])
        states.append(xs)
        totals_hist.append(tots)
        x_now, xc_now, tot_now = xs[:, :, -1], xcs[:, :, -1], tots[:, :, -1]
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


def _stack(arrays: list[np.ndarray], cols: slice) -> np.ndarray:
    """Per-flight (rows, periods) inputs -> (rows, periods * count), period-major columns.

    Inputs constant over the chunk are passed once per flight, (rows, count), and
    ``mapaccum`` repeats them: far less data to copy into CasADi for long batches.
    """
    if all(np.all(a[:, cols] == a[:, cols.start : cols.start + 1]) for a in arrays):
        return np.stack([a[:, cols.start] for a in arrays], axis=1)
    block = np.stack([a[:, cols] for a in arrays], axis=2)
    return block.reshape(block.shape[0], -1)


def _split(matrix, count: int, periods: int) -> np.ndarray:
    """(rows, periods * count) period-major output -> (rows, count, periods), a copy."""
    a = np.array(matrix, dtype=float)
    return a.reshape(a.shape[0], periods, count).transpose(0, 2, 1)


def _sample(model, reference, disturbances, steps, dt, layout, sample_inputs):
    from ._disturbances import Disturbances

    time = np.arange(steps + 1) * dt
    ref = np.asarray(reference.sample(time).as_array(), dtype=float)
    dist = (disturbances or Disturbances()).sample(time[:-1], layout)
    del sample_inputs
    return time, ref, dist


def _batched(loop, period: ca.Function, periods: int, count: int, threads: int) -> ca.Function:
    """The period mapped over ``count`` flights (threads), then iterated ``periods`` times."""
    store = loop.__dict__.setdefault("_batched", {})
    key = (id(period), periods, count, threads)
    if key not in store:
        mapped = (
            period.map(count, "thread", threads)
            if count > 1 and threads > 1
            else (period.map(count) if count > 1 else period)
        )
        store[key] = (period, mapped.mapaccum(f"{period.name()}_b{count}_x{periods}", periods, 3))
    return store[key][1]
