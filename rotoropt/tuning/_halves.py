"""The tuning flights in two halves, the second evaluated in a forked process.

CasADi's ``map(..., "thread")`` runs serially in this build of CasADi (measured: the same
CPU per wall second as ``"serial"``), and a CasADi call keeps Python's GIL, so threads do
not run flights at once either. The cost and gradient of :func:`rotoropt.tune_pid` are
therefore split into two halves of the flights (scenarios x plants), each a Function of the
gains and term weights with its flights' data as constants; :class:`Halves` evaluates the
second half in a child process forked once the Functions exist (it inherits them, nothing
is pickled but the gains and the results), while the parent evaluates the first, and adds
the halves. Where ``fork`` is not available, the machine has one core, or the process runs
other Python threads when the first half is asked for (a fork copies only the calling
thread, so a lock another thread holds would never be released in the child), both halves
run in the parent: the same Functions, the same sum, the same numbers.
"""

from __future__ import annotations

import multiprocessing
import os
import threading
import weakref

import casadi as ca
import numpy as np

__all__ = ["Halves", "part_functions", "split_flights"]


def split_flights(m: int) -> tuple[np.ndarray, ...]:
    """Flight indices of the halves (the first gets the extra flight of an odd ``m``)."""
    first = (m + 1) // 2
    return tuple(part for part in (np.arange(first), np.arange(first, m)) if part.size)


def _serve(connection, functions: dict) -> None:
    """The child's loop: ``(kind, args)`` in, the outputs of ``functions[kind]`` out."""
    while True:
        try:
            request = connection.recv()
        except EOFError:
            return
        if request is None:
            return
        kind, args = request
        try:
            connection.send([np.asarray(v, float) for v in functions[kind](*args)])
        except Exception as error:  # noqa: BLE001 - handed to the parent, which raises
            connection.send(error)


def _stop(process, connection) -> None:
    try:
        connection.send(None)
        connection.close()
    except (OSError, ValueError):
        pass
    process.join(timeout=5)
    if process.is_alive():
        process.terminate()


class Halves:
    """``kind -> (outputs of the first half, outputs of the second)``.

    Parameters
    ----------
    parts : tuple of dict
        Per half, ``kind -> casadi.Function`` (the same kinds in every half).
    fork : bool, optional
        Evaluate the second half in a forked child; by default when the ``fork`` start
        method exists and the machine has at least two cores.
    """

    def __init__(self, parts: tuple[dict, ...], fork: bool | None = None):
        self._parts = parts
        if fork is None:
            fork = (
                len(parts) == 2
                and "fork" in multiprocessing.get_all_start_methods()
                and (os.cpu_count() or 1) >= 2
            )
        self._fork = bool(fork) and len(parts) == 2
        self._connection = None
        self._process = None

    @property
    def forked(self) -> bool:
        """Whether the second half runs in a child process (once started)."""
        return self._process is not None

    def _start(self) -> None:
        context = multiprocessing.get_context("fork")
        self._connection, child = context.Pipe()
        self._process = context.Process(
            target=_serve, args=(child, self._parts[1]), daemon=True, name="rotoropt-tuning"
        )
        self._process.start()
        child.close()
        weakref.finalize(self, _stop, self._process, self._connection)

    def __call__(self, kind: str, *args) -> list[list[np.ndarray]]:
        """The outputs of ``kind`` for every half, in order."""
        threaded = self._process is None and threading.active_count() > 1
        if not self._fork or threaded:
            return [[np.asarray(v, float) for v in part[kind](*args)] for part in self._parts]
        if self._process is None:
            self._start()
        self._connection.send((kind, args))
        first = [np.asarray(v, float) for v in self._parts[0][kind](*args)]
        second = self._connection.recv()
        if isinstance(second, Exception):
            raise second
        return [first, second]

    def close(self) -> None:
        """Stop the child process (if any); later calls start a new one."""
        if self._process is not None:
            _stop(self._process, self._connection)
            self._process = self._connection = None


def part_functions(one: ca.Function, data: dict, names: tuple[str, ...], terms: int) -> tuple:
    """Per half of the flights, ``{"cost": (gains, term_weights) -> (sums, excess),
    "gradient": ... -> (sums, excess, dJ/dgains)}`` with the half's data as constants.

    ``one`` is one flight's Function (its inputs: gains, then ``names`` in order, a data
    array with ``m`` times its columns holding one block per flight, others shared);
    ``sums`` (terms,) are the half's weighted term sums, ``excess`` its flights' soft-max
    excesses, ``J = sums . term_weights``."""
    m = data["weights"].size
    g = ca.MX.sym("gains", one.size1_in(0))
    term_weights = ca.MX.sym("term_weights", terms)
    parts = []
    for flights in split_flights(m):
        args = []
        for k, name in enumerate(names):
            value = np.atleast_2d(np.asarray(data[name], float).T).T
            width = one.size2_in(k + 1)
            if value.shape[1] == m * width:  # one block per flight, else shared
                columns = np.concatenate([np.arange(f * width, (f + 1) * width) for f in flights])
                value = value[:, columns]
            args.append(ca.DM(value))
        res = one.map(flights.size)(g, *args)
        sums = res[0:terms, :] @ ca.DM(data["weights"][flights])
        excess = res[terms, :].T
        j = ca.dot(sums, term_weights)
        dj = ca.jtimes(j, g, ca.MX.ones(1), True).T
        parts.append(
            {
                "cost": ca.Function("tuning_half_cost", [g, term_weights], [sums, excess]),
                "gradient": ca.Function(
                    "tuning_half_gradient", [g, term_weights], [sums, excess, dj]
                ),
            }
        )
    return tuple(parts)
