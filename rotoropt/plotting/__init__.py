"""Layer 8: matplotlib figures of flights and open-loop runs (matplotlib imported on use)."""

from ._figures import plot_open_loop as plot_open_loop
from ._flight import plot_flight as plot_flight

__all__ = ["plot_flight", "plot_open_loop"]
