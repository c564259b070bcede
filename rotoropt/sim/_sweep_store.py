"""The result of a sweep as an ``xarray.Dataset``, kept in memory or streamed to zarr.

Dimensions ``(case, sample)`` for the metrics and the outcome, ``(case, sample, time)`` for
the time series. Coordinates: every label of the cases along ``case`` (the swept
parameters), the sample's draws along ``sample`` (``mass_scale``, ``inertia_scale``,
``k_thrust_scale``, ``seed``), and ``time``.

With a zarr store the skeleton (coordinates and empty variables) is written first and each
chunk's block goes into its region as the chunk arrives, so the sweep never holds more
than one chunk: the result is the store opened lazily.
"""

from __future__ import annotations

import numpy as np

from ._sweep_run import METRICS, SERIES, STATUS, ChunkResult

__all__ = ["Collector"]


def _xarray():
    try:
        import xarray
    except ImportError as error:
        raise ImportError(
            "rotoropt.sim.sweep needs xarray: pip install 'rotoropt[sweep]'"
        ) from error
    return xarray


def _case_coordinates(cases) -> dict:
    keys = list(dict.fromkeys(key for case in cases for key in case.labels))
    coords = {}
    for key in keys:
        values = [case.labels.get(key) for case in cases]
        numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
        coords[key] = (
            ("case",),
            np.array(values, float)
            if numeric
            else np.array(["" if v is None else str(v) for v in values]),
        )
    return coords


class Collector:
    """Receives :class:`ChunkResult` blocks and builds the Dataset (or the zarr store)."""

    def __init__(self, cases, samples, scales, seeds, n_time, output_dt, series, attrs, store):
        xr = _xarray()
        self.positions = {int(s): k for k, s in enumerate(samples)}
        self.series = series
        self.store = store
        shape = (len(cases), len(samples))
        coords = {
            "case": np.arange(len(cases)),
            "sample": np.asarray(samples, dtype=np.int64),
            **_case_coordinates(cases),
            "mass_scale": (("sample",), scales[:, 0]),
            "inertia_scale": (("sample",), scales[:, 1]),
            "k_thrust_scale": (("sample",), scales[:, 2]),
            "seed": (("sample",), seeds),
        }
        if series:
            coords["time"] = np.arange(n_time) * output_dt
        # zarr chunks (one case's samples; time series in blocks of 64 flights) follow
        # these dask chunks; a chunk's region is written by this process alone.
        empty = _lazy_empty if store is not None else _empty
        per = (1, max(1, min(len(samples), 64)), n_time)
        data = {name: (("case", "sample"), empty(shape, float, (1, shape[1]))) for name in METRICS}
        data["status"] = (("case", "sample"), empty(shape, np.int8, (1, shape[1]), fill=-1))
        data["failure_time"] = (("case", "sample"), empty(shape, float, (1, shape[1])))
        data["retried"] = (("case",), empty(shape[:1], bool, (1,), fill=False))
        if series:
            for name in SERIES:
                data[name] = (("case", "sample", "time"), empty((*shape, n_time), float, per))
        self.dataset = xr.Dataset(data, coords=coords, attrs=attrs)
        for name, unit in METRICS.items():
            self.dataset[name].attrs["units"] = unit
        self.dataset["status"].attrs.update(
            flag_values=list(STATUS), flag_meanings=" ".join(STATUS.values())
        )
        self.retried: set[int] = set()
        if store is not None:
            # Format 2: it has fixed-length strings (the labels) in its specification.
            self.dataset.to_zarr(store, mode="w", compute=False, zarr_format=2)

    def add(self, result: ChunkResult, retried: bool) -> None:
        """Put one chunk's block in place."""
        rows = [self.positions[s] for s in result.samples]
        first, last = rows[0], rows[-1] + 1
        assert rows == list(range(first, last)), "chunks are contiguous runs of samples"
        c = result.case_index
        block = {name: result.metrics[:, k] for k, name in enumerate(METRICS)}
        block["status"] = result.status
        block["failure_time"] = result.failure_time
        if self.series:
            block.update({name: result.series[..., k] for k, name in enumerate(SERIES)})
        if retried:
            self.retried.add(c)
        if self.store is None:
            for name, values in block.items():
                self.dataset[name].values[c, first:last] = values
            if retried:
                self.dataset["retried"].values[c] = True
            return
        xr = _xarray()
        region = {"case": slice(c, c + 1), "sample": slice(first, last)}
        dims = {name: self.dataset[name].dims for name in block}
        part = xr.Dataset({name: (dims[name], values[None]) for name, values in block.items()})
        part.to_zarr(self.store, region=region, zarr_format=2)
        if retried:
            flag = xr.Dataset({"retried": (("case",), np.array([True]))})
            flag.to_zarr(self.store, region={"case": slice(c, c + 1)}, zarr_format=2)

    def finish(self):
        """The Dataset: in memory, or the zarr store opened lazily."""
        retried = sorted(self.retried)
        if self.store is None:
            self.dataset.attrs["retried_cases"] = retried
            return self.dataset
        xr = _xarray()
        import zarr

        group = zarr.open_group(self.store, mode="a", zarr_format=2)
        group.attrs["retried_cases"] = retried
        zarr.consolidate_metadata(self.store, zarr_format=2)
        return xr.open_zarr(self.store)


def _empty(shape, dtype, chunks, fill=None):
    return np.full(shape, np.nan if fill is None else fill, dtype=dtype)


def _lazy_empty(shape, dtype, chunks, fill=None):
    import dask.array as da

    return da.full(shape, np.nan if fill is None else fill, dtype=dtype, chunks=chunks)
