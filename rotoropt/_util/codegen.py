"""C code generation of CasADi Functions, compiled with the system C compiler and cached.

The cache key is a SHA-256 of the generated C code, the compiler flags and the
compiler's version (and, with ``-march=native``, the CPU), so a library is rebuilt
exactly when something that shapes it changes. Libraries live in
``$ROTOROPT_CACHE_DIR`` or ``~/.cache/rotoropt``. Without a compiler,
:func:`compile_function` returns ``None`` and callers run CasADi's SX virtual machine.
Each compile is logged at INFO level on the ``rotoropt.codegen`` logger (the first run of
a large Function can take tens of seconds of gcc).
"""

from __future__ import annotations

import hashlib
import logging
import os
import platform
import shutil
import subprocess
import tempfile
import time
from functools import lru_cache
from pathlib import Path

import casadi as ca

from rotoropt.errors import CompileError

__all__ = [
    "CompileError",
    "DEFAULT_FLAGS",
    "cache_dir",
    "compile_function",
    "compiled_or_vm",
    "compiler",
]

_LOG = logging.getLogger("rotoropt.codegen")

DEFAULT_FLAGS = ("-O3", "-march=native", "-ffp-contract=off", "-shared", "-fPIC")
"""gcc flags. ``-ffp-contract=off`` keeps rounding identical to the SX virtual machine
(no fused multiply-adds), so compiled and interpreted runs agree to rounding."""


def cache_dir() -> Path:
    """``$ROTOROPT_CACHE_DIR`` if set, else ``~/.cache/rotoropt``."""
    env = os.environ.get("ROTOROPT_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "rotoropt"


def compiler() -> str | None:
    """Path of the C compiler (``$CC`` or gcc / cc on the PATH), or ``None``."""
    for name in (os.environ.get("CC"), "gcc", "cc"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


@lru_cache(maxsize=8)
def _compiler_identity(cc: str, native: bool) -> str:
    version = subprocess.run([cc, "--version"], capture_output=True, text=True).stdout
    identity = version.splitlines()[0] if version else cc
    if native:
        cpu = platform.processor() or platform.machine()
        try:
            for line in Path("/proc/cpuinfo").read_text().splitlines():
                if line.startswith(("model name", "flags")):
                    cpu += line
        except OSError:
            pass
        identity += cpu
    return identity


def generate_code(function: ca.Function, *, reverse: bool = False) -> str:
    """The C source of ``function`` (with its name as the entry point); with ``reverse``
    also its one-adjoint reverse derivative ``adj1_<name>``, the symbol through which
    ``casadi.external`` differentiates the loaded function."""
    # The generator writes into the folder given as its prefix, never into the working
    # directory (a chdir would race with other threads generating code).
    with tempfile.TemporaryDirectory() as tmp:
        name = f"{function.name()}.c"
        generator = ca.CodeGenerator(name, {"with_header": False})
        generator.add(function)
        if reverse:
            generator.add(function.reverse(1))
        written = generator.generate(tmp + os.sep)
        return Path(written).read_text()


def compile_function(
    function: ca.Function,
    *,
    flags: tuple[str, ...] = DEFAULT_FLAGS,
    directory: str | Path | None = None,
    timings: dict | None = None,
    reverse: bool = False,
) -> ca.Function | None:
    """``function`` compiled to a shared library and loaded with ``casadi.external``.

    Returns ``None`` when no C compiler is found. A library already in the cache is
    loaded without compiling. ``timings``, if given, receives ``generate``,
    ``compile`` (0 on a cache hit) and ``load`` in seconds. ``reverse`` compiles the
    reverse derivative too, so that the loaded Function can be differentiated in reverse
    mode (e.g. inside an MX ``mapaccum``).

    Raises
    ------
    CompileError
        When the compiler runs but fails.
    """
    cc = compiler()
    if cc is None:
        return None
    start = time.perf_counter()
    code = generate_code(function, reverse=reverse)
    generated = time.perf_counter()
    key = hashlib.sha256(
        "\n".join(
            [code, " ".join(flags), _compiler_identity(cc, "-march=native" in flags)]
        ).encode()
    ).hexdigest()[:20]
    folder = Path(directory) if directory is not None else cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    library = folder / f"{function.name()}_{key}.so"
    compile_time = 0.0
    if not library.exists():
        with tempfile.TemporaryDirectory(dir=folder) as tmp:
            source = Path(tmp) / f"{function.name()}.c"
            source.write_text(code)
            target = Path(tmp) / library.name
            result = subprocess.run(
                [cc, *flags, str(source), "-o", str(target), "-lm"],
                capture_output=True,
                text=True,
            )
            if result.returncode != 0:
                raise CompileError(
                    f"{cc} failed on {function.name()} ({result.returncode}):\n"
                    f"{result.stderr[-4000:]}"
                )
            os.replace(target, library)  # atomic: concurrent runs never see half a file
        compile_time = time.perf_counter() - generated
        _LOG.info(
            "compiled %s (%d kB of C) in %.1f s into %s",
            function.name(),
            len(code) // 1000,
            compile_time,
            folder,
        )
    loaded = ca.external(function.name(), str(library))
    if timings is not None:
        timings.update(
            generate=generated - start,
            compile=compile_time,
            load=time.perf_counter() - generated - compile_time,
            library=str(library),
        )
    return loaded


def compiled_or_vm(function: ca.Function, compiled: bool | None) -> tuple[ca.Function, bool]:
    """``(function', is_compiled)``: ``function`` compiled and cached, or as it is.

    ``compiled``: ``None`` compiles when a C compiler is found, ``True`` requires one
    (``RuntimeError`` without), ``False`` never compiles (CasADi's SX virtual machine).
    """
    if compiled is False:
        return function, False
    built = compile_function(function)
    if built is None:
        if compiled:
            raise RuntimeError("compiled=True but no C compiler (gcc/cc or $CC) was found")
        return function, False
    return built, True
