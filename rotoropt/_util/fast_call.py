"""Calling a CasADi Function on large numpy arrays without per-element conversion.

A plain ``function(*arrays)`` converts every numpy argument to a ``casadi.DM`` and every
result back, element by element: about 10 million numbers per second, measured here.
A closed-loop flight moves far more data than that (the per-step log of a 1,000-step
chunk is 60,000 numbers; a batch of 1,000 flights carries its gains and parameters at
every period), so the conversion, not the simulation, set the speed. A
:class:`BoundFunction` binds preallocated numpy buffers to the Function once
(``Function.buffer``); each call is then one numpy copy per argument into them.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["BoundFunction", "BufferedFunction", "evaluate"]


class BufferedFunction:
    """A CasADi Function called through preallocated numpy buffers (about 3 us per call).

    Inputs and outputs are flat float arrays of the nonzeros (column-major for matrices).
    Call with the values (each copied into :attr:`args`), or assign to ``args[i][:]`` and
    call with fewer; read :attr:`results` afterwards. The result arrays are reused: copy
    them to keep them. One instance is not safe to call from two threads at once.

    Raises
    ------
    RuntimeError
        From a call, when the evaluation reports a failure.
    """

    def __init__(self, function: ca.Function) -> None:
        self.function = function
        self._buffer, self._trigger = function.buffer()
        self.args = [np.zeros(function.nnz_in(i)) for i in range(function.n_in())]
        self.results = [np.zeros(function.nnz_out(i)) for i in range(function.n_out())]
        for i, a in enumerate(self.args):
            self._buffer.set_arg(i, memoryview(a))
        for i, r in enumerate(self.results):
            self._buffer.set_res(i, memoryview(r))

    def __call__(self, *values) -> list[np.ndarray]:
        for target, value in zip(self.args, values, strict=False):
            target[:] = value
        self._evaluate()
        return self.results

    def _evaluate(self) -> None:
        self._trigger()
        if self._buffer.ret() != 0:
            raise RuntimeError(
                f"evaluating {self.function.name()} failed (return code {self._buffer.ret()})"
            )


class BoundFunction(BufferedFunction):
    """A dense CasADi Function evaluated on ``(rows, cols)`` numpy arrays through bound
    buffers: :class:`BufferedFunction` with the shapes checked and narrower arguments
    repeated, for the large arrays of whole flights.

    Parameters
    ----------
    function : casadi.Function
        Dense inputs and outputs.
    """

    def __init__(self, function: ca.Function) -> None:
        for i in range(function.n_in()):
            if not function.sparsity_in(i).is_dense():
                raise ValueError(f"{function.name()}: input {function.name_in(i)} is not dense")
        super().__init__(function)
        # Column-major (rows, cols) is C-ordered (cols, rows): views of the flat buffers.
        self._shaped_args = [a.reshape(function.size_in(i)[::-1]) for i, a in enumerate(self.args)]
        self._shaped_results = [
            r.reshape(function.size_out(i)[::-1]).T for i, r in enumerate(self.results)
        ]

    def __call__(self, *args) -> list[np.ndarray]:
        """Evaluate on ``args`` (one per input, shaped as it, ``(rows, cols)``).

        A vector stands for a column. As in a CasADi call, an argument with fewer
        columns than its input (``cols`` a whole multiple of them) is repeated across
        it. Returns one ``(rows, cols)`` array per output (views of reused buffers).

        Raises
        ------
        ValueError
            When an argument's shape does not fit its input (the message names it).
        RuntimeError
            When the evaluation reports a failure.
        """
        function = self.function
        if len(args) != function.n_in():
            raise ValueError(
                f"{function.name()} takes {function.n_in()} inputs ({function.name_in()}), "
                f"got {len(args)}"
            )
        for i, (target, arg) in enumerate(zip(self._shaped_args, args, strict=True)):
            cols, rows = target.shape
            value = np.asarray(arg, dtype=float)
            if value.ndim < 2:
                value = value.reshape(rows, -1) if value.size == rows else value
            if value.ndim != 2 or value.shape[0] != rows or cols % value.shape[1]:
                raise ValueError(
                    f"{function.name()}: input {function.name_in(i)} is {rows} x {cols}; "
                    f"got shape {np.shape(arg)}"
                )
            # Repeating by broadcasting writes each number once, with no temporary copy.
            target.reshape(cols // value.shape[1], value.shape[1], rows)[:] = value.T
        self._evaluate()
        return self._shaped_results


def evaluate(function: ca.Function, *args) -> list[np.ndarray]:
    """``function(*args)`` on numpy arrays, through bound buffers; fresh result arrays.

    See :meth:`BoundFunction.__call__` for the argument shapes and errors.
    """
    return [r.copy() for r in BoundFunction(function)(*args)]
