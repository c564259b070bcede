"""CasADi Functions compiled to C and called fast: the machinery every rotoropt run uses,
public for scripts that build their own Functions from a :class:`~rotoropt.Model`.

- :func:`compile_function` generates C, compiles it with the system compiler and loads it,
  cached on disk by content (:func:`cache_dir`); :func:`compiled_or_vm` falls back to
  CasADi's virtual machine when there is no compiler (``compiled=None``).
- :class:`BoundFunction`, :class:`BufferedFunction` and :func:`evaluate` call a Function
  with numpy arrays through preallocated buffers, without the conversion to and from
  ``DM`` of a plain call.
"""

from rotoropt._util.codegen import DEFAULT_FLAGS as DEFAULT_FLAGS
from rotoropt._util.codegen import cache_dir as cache_dir
from rotoropt._util.codegen import compile_function as compile_function
from rotoropt._util.codegen import compiled_or_vm as compiled_or_vm
from rotoropt._util.codegen import compiler as compiler
from rotoropt._util.fast_call import BoundFunction as BoundFunction
from rotoropt._util.fast_call import BufferedFunction as BufferedFunction
from rotoropt._util.fast_call import evaluate as evaluate

__all__ = [
    "DEFAULT_FLAGS",
    "BoundFunction",
    "BufferedFunction",
    "cache_dir",
    "compile_function",
    "compiled_or_vm",
    "compiler",
    "evaluate",
]
