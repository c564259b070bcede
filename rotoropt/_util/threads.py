"""One BLAS thread where thread counts could change a simulated result.

OpenBLAS splits a matrix product among its threads, and the split changes the order of
the additions: the same product with one thread and with two can differ in the last
bits. The MPCs' set-up (Riccati, matrix exponential, condensing) and their per-step
products run through numpy, so a flight flown with a Python controller would depend on
the machine's core count. :func:`one_blas_thread` pins BLAS to one thread for a block
(through threadpoolctl; about 10 us to enter, so it wraps whole flights and set-ups, not
single steps).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from functools import cache

__all__ = ["one_blas_thread"]


@cache
def _controller():
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


@contextlib.contextmanager
def one_blas_thread() -> Iterator[None]:
    """Run the block with BLAS (and OpenMP, where a BLAS uses it) on one thread."""
    with _controller().limit(limits=1):
        yield
