"""Layer 6: closed-loop flights: :func:`fly` (one flight, the PID compiled or any
:class:`Controller`), :func:`fly_batch` (many PID flights in one compiled call), their
:class:`FlightResult` and :class:`BatchResult`, the compiled :class:`ClosedLoop` and
:func:`flight_metrics`. See docs/closed-loop.md.
"""

from ._batch import fly_batch as fly_batch
from ._closed_loop import ClosedLoop as ClosedLoop
from ._fly import Controller as Controller
from ._fly import fly as fly
from ._metrics import FlightMetrics as FlightMetrics
from ._metrics import flight_metrics as flight_metrics
from ._results import BatchResult as BatchResult
from ._results import FlightResult as FlightResult

__all__ = [
    "BatchResult",
    "ClosedLoop",
    "Controller",
    "FlightMetrics",
    "FlightResult",
    "flight_metrics",
    "fly",
    "fly_batch",
]
