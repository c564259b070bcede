"""How the MPCs call OSQP: what a solve's status means, and where OSQP's messages go.

OSQP reports through its Python ``stdout`` (for example ``ERROR in
osqp_update_data_mat: new KKT matrix is not quasidefinite``). A controller must never
write to a user's standard output (``rotoropt fly --json`` prints JSON there), so every
call into OSQP runs inside :func:`solver_output_to_log`, which sends that text to the
``rotoropt.mpc`` logger at debug level instead.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator
from dataclasses import dataclass

import osqp

__all__ = ["SolveReport", "report", "solver_output_to_log", "update_failed"]

_LOG = logging.getLogger("rotoropt.mpc")
_SOLVED = osqp.SolverStatus.OSQP_SOLVED
_INACCURATE = osqp.SolverStatus.OSQP_SOLVED_INACCURATE
_ITERATION_CAP = osqp.SolverStatus.OSQP_MAX_ITER_REACHED
_TIME_CAP = osqp.SolverStatus.OSQP_TIME_LIMIT_REACHED


@dataclass(frozen=True)
class SolveReport:
    """What one OSQP solve gave."""

    status: str
    """OSQP's status text."""
    usable: bool
    """The iterate may be applied: solved (to the tolerance or inaccurately) or stopped by
    a cap. Infeasible, non-convex and unsolved answers are not usable."""
    exact: bool
    """Solved to the requested tolerance."""
    iteration_limited: bool
    """Stopped by the iteration budget."""
    time_limited: bool
    """Stopped by the opt-in wall-clock cap, whatever status OSQP gave it (a capped solve
    can come back as "solved inaccurate")."""
    iterations: int
    residual: float
    """Primal residual ``|A z - proj(A z)|_inf``."""


def report(info, real_time: float | None) -> SolveReport:
    """Classify a solve from OSQP's ``info``; ``real_time`` is the wall-clock cap (s) or
    ``None``. With a cap, a solve that is not exact and used the whole budget counts as
    time-limited (the clock, not the iterations, decided its answer)."""
    status = info.status_val
    time_limited = status == _TIME_CAP or (
        real_time is not None and status != _SOLVED and float(info.run_time) >= real_time
    )
    return SolveReport(
        status=str(info.status),
        usable=status in (_SOLVED, _INACCURATE, _ITERATION_CAP, _TIME_CAP),
        exact=status == _SOLVED,
        iteration_limited=status == _ITERATION_CAP and not time_limited,
        time_limited=time_limited,
        iterations=int(info.iter),
        residual=float(info.prim_res),
    )


class _LogWriter:
    """A text stream that hands each line written to it to the logger."""

    def __init__(self) -> None:
        self._pending = ""

    def write(self, text: str) -> int:
        lines = (self._pending + text).split("\n")
        self._pending = lines.pop()
        for line in lines:
            if line.strip():
                _LOG.debug("OSQP: %s", line.strip())
        return len(text)

    def flush(self) -> None:
        if self._pending.strip():
            _LOG.debug("OSQP: %s", self._pending.strip())
        self._pending = ""


@contextlib.contextmanager
def solver_output_to_log() -> Iterator[None]:
    """Route what OSQP prints during the block to the ``rotoropt.mpc`` logger."""
    writer = _LogWriter()
    with contextlib.redirect_stdout(writer):
        try:
            yield
        finally:
            writer.flush()


def update_failed(code) -> bool:
    """OSQP's ``update_data_*`` return code: non-zero (or a Python error) means failure."""
    return code is not None and int(code) != 0
