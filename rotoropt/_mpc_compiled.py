"""The MPCs' per-step CasADi Functions compiled to C when a compiler is there."""

from __future__ import annotations

import casadi as ca

from ._codegen import compile_function

__all__ = ["maybe_compiled"]


def maybe_compiled(function: ca.Function, compiled: bool | None) -> tuple[ca.Function, bool]:
    """``(function', is_compiled)``: ``function`` compiled and cached by
    :mod:`rotoropt._codegen` (``compiled`` None: when a C compiler is found; True: a
    compiler is required; False: never, CasADi's SX virtual machine runs it)."""
    if compiled is False:
        return function, False
    built = compile_function(function)
    if built is None:
        if compiled:
            raise RuntimeError("compiled=True, but no C compiler was found (set $CC)")
        return function, False
    return built, True
