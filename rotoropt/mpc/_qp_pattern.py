"""Fixed sparsity patterns of the RTI's OSQP matrices, gathered block by block.

OSQP's ``P`` and ``A`` keep one pattern for a whole flight (:mod:`rotoropt.mpc._rti`):
each entry's value is read, on every step, from one index of a value vector.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["Triplets"]


def _pattern(rows, cols, sources, shape, *, upper=False):
    """CSC pattern of COO entries, and for each CSC entry the index of its source value."""
    rows, cols, sources = (np.concatenate(v) for v in (rows, cols, sources))
    if upper:
        keep = rows <= cols
        rows, cols, sources = rows[keep], cols[keep], sources[keep]
    tags = sp.csc_matrix((np.arange(1, len(rows) + 1, dtype=float), (rows, cols)), shape=shape)
    tags.sort_indices()
    if tags.nnz != len(rows):
        raise RuntimeError("internal: duplicate entries in the QP pattern")
    order = tags.data.astype(int) - 1
    return tags, sources[order]


class Triplets:
    """COO entries of a QP matrix and the value-vector index of each, gathered block by block."""

    def __init__(self) -> None:
        self.rows, self.cols, self.sources = [], [], []

    def add(self, rows, cols, sources) -> None:
        shape = np.asarray(rows).shape
        self.rows.append(np.asarray(rows).ravel())
        self.cols.append(np.asarray(cols).ravel())
        self.sources.append(np.broadcast_to(np.asarray(sources), shape).ravel())

    def pattern(self, shape, *, upper=False):
        return _pattern(self.rows, self.cols, self.sources, shape, upper=upper)
