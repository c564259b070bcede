"""Layer 6: closed-loop flights: :func:`fly` (one flight, the PID compiled or any
:class:`Controller`), :func:`fly_batch` (many PID flights in one compiled call), their
:class:`FlightResult` and :class:`BatchResult`, the compiled :class:`ClosedLoop` and
:func:`flight_metrics`; for benchmarks and custom loops, the pieces ``fly`` and
``fly_batch`` run: :func:`initial_state`, :func:`initial_controller_state`,
:func:`batched_function` and their chunk sizes. See docs/closed-loop.md.

Monte-Carlo sweeps: :func:`sweep` of :class:`SweepCase` objects (:func:`sweep_grid`, a
:class:`Dispersion` of the plant) in this process or on Dask (:func:`sweep_cluster`),
:func:`sweep_summary`. See docs/sweeps.md.
"""

from ._batch import CHUNK_COLUMNS as CHUNK_COLUMNS
from ._batch import batched_function as batched_function
from ._batch import fly_batch as fly_batch
from ._closed_loop import ClosedLoop as ClosedLoop
from ._fly import Controller as Controller
from ._fly import fly as fly
from ._metrics import FlightMetrics as FlightMetrics
from ._metrics import flight_metrics as flight_metrics
from ._results import BatchResult as BatchResult
from ._results import FlightResult as FlightResult
from ._setup import CHUNK_SECONDS as CHUNK_SECONDS
from ._setup import initial_controller_state as initial_controller_state
from ._setup import initial_state as initial_state
from ._sweep import sweep as sweep
from ._sweep_exec import stop_workers as stop_workers
from ._sweep_exec import sweep_cluster as sweep_cluster
from ._sweep_spec import Dispersion as Dispersion
from ._sweep_spec import SweepCase as SweepCase
from ._sweep_spec import sweep_grid as sweep_grid
from ._sweep_stats import sweep_summary as sweep_summary

__all__ = [
    "CHUNK_COLUMNS",
    "CHUNK_SECONDS",
    "BatchResult",
    "ClosedLoop",
    "Controller",
    "Dispersion",
    "FlightMetrics",
    "FlightResult",
    "SweepCase",
    "batched_function",
    "flight_metrics",
    "fly",
    "fly_batch",
    "initial_controller_state",
    "initial_state",
    "sweep",
    "stop_workers",
    "sweep_cluster",
    "sweep_grid",
    "sweep_summary",
]
