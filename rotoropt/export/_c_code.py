"""C export: the model, the closed loop or the PID controller as self-contained C code.

:func:`export_c` generates C with CasADi's code generator from the same Functions the
rest of rotoropt evaluates (:class:`Model`'s dynamics, an explicit Runge-Kutta step,
``ClosedLoop.period``, the update functions of ``_pid``), and writes a header whose
comment documents every input and output (size, meaning, unit), an example
``main.c``, a ``Makefile`` and a ``README.txt`` with the one-line compiler command.
The generated code needs only the C standard library and ``-lm``. See ``docs/c-export.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from rotoropt._util.output import output_directory, replace_into
from rotoropt.errors import ExportError
from rotoropt.export._files import header_comment, main_c, makefile, readme
from rotoropt.export._functions import (
    closed_loop_functions,
    controller_functions,
    dynamics_functions,
)
from rotoropt.export._ports import FunctionSignature, Port
from rotoropt.model._integrators import as_tableau
from rotoropt.model._model import Model
from rotoropt.pid._gains import PidGains, default_gains
from rotoropt.pid._gains_file import load_gains
from rotoropt.sim._setup import resolve_model

__all__ = ["EXPORT_KINDS", "ExportResult", "FunctionSignature", "Port", "export_c"]

EXPORT_KINDS = ("dynamics", "closed-loop", "controller")
"""What :func:`export_c` can write."""


@dataclass(frozen=True)
class ExportResult:
    """What :func:`export_c` wrote."""

    directory: Path
    what: str
    vehicle: str
    files: tuple[Path, ...]
    """Every file written: the C source and header, ``main.c``, ``Makefile``, ``README.txt``."""
    signatures: tuple[FunctionSignature, ...]
    functions: tuple[ca.Function, ...]
    """The exported CasADi Functions (same order as :attr:`signatures`), to evaluate in Python."""
    example_inputs: tuple[tuple[np.ndarray, ...], ...]
    """The inputs written into ``main.c`` for each function."""
    build_command: str
    """The compiler command (run in :attr:`directory`) that builds the example."""


# ----------------------------------------------------------------- export
def _resolve_gains(model: Model, gains, dt: float) -> PidGains:
    if gains is None:
        return default_gains(model, dt=dt)
    if isinstance(gains, PidGains):
        return gains
    return load_gains(gains, base=default_gains(model, dt=dt))


def _check_directory(out_dir: Path, force: bool) -> None:
    if out_dir.exists() and not out_dir.is_dir():
        raise ExportError(f"out_dir = {str(out_dir)!r} exists and is not a directory")
    try:
        output_directory(out_dir, what="out_dir")
    except OSError as error:
        raise ExportError(str(error)) from None
    if out_dir.is_dir() and any(out_dir.iterdir()) and not force:
        raise ExportError(
            f"out_dir = {str(out_dir)!r} exists and is not empty; choose a new directory or "
            "pass force=True (CLI: --force) to overwrite the exported files in it"
        )


def export_c(
    vehicle,
    what: str,
    out_dir: str | Path,
    *,
    gains: PidGains | str | Path | None = None,
    motors: bool = False,
    dt: float = 1e-3,
    integrator: str | None = None,
    force: bool = False,
) -> ExportResult:
    """Write self-contained C code of the model, the closed loop or the PID controller.

    Parameters
    ----------
    vehicle : Vehicle, Model, preset name or vehicle file path
    what : {"dynamics", "closed-loop", "controller"}
        ``dynamics``: ``dynamics(x, omega) -> xdot`` and ``dynamics_step(x, omega) ->
        x_next`` (one explicit Runge-Kutta step of ``dt``), nominal parameters, no wind;
        with ``motors`` also ``dynamics_motors(x, v)`` and ``dynamics_motors_step``.
        ``closed-loop``: ``closed_loop_period``, the plant and the cascaded PID for one
        outer period (``ClosedLoop.period``), gains and parameters as inputs.
        ``controller``: ``controller_outer`` (call at the outer rate),
        ``controller_inner`` (inner rate) and with ``motors`` ``controller_speed_loop``;
        gains are an input, the controller's model parameters are the nominal ones.
    out_dir : path
        Created if missing. An existing non-empty directory needs ``force``.
    gains : PidGains or gains TOML path, optional
        Example gains written into ``main.c`` (and, for the controller and the closed
        loop, their rates); :func:`default_gains` by default. Not for ``dynamics``.
    motors : bool
        Include the BLDC motor dynamics (and the speed loop).
    dt : float, s
        Physics step of ``dynamics_step`` and of the closed loop; positive.
    integrator : {"rk4", "heun", "rk3", "euler"}, optional
        Runge-Kutta method; RK4 for ``dynamics``, Heun for the closed loop (as :func:`fly`).
    force : bool
        Overwrite the exported files in a non-empty ``out_dir`` (other files are kept).

    Returns
    -------
    ExportResult

    Raises
    ------
    ExportError
        For an unknown ``what``, a non-positive ``dt``, a non-empty ``out_dir`` without
        ``force``, gains given for ``dynamics``, or a blade-element vehicle (its
        rootfinder cannot be generated as C).
    """
    _check_arguments(what, dt, gains)
    out_dir = Path(out_dir)
    _check_directory(out_dir, force)
    model = _exportable_model(vehicle)
    items = _export_functions(model, what, gains, motors, dt, integrator)
    functions = tuple(item[0] for item in items)
    signatures = tuple(item[1] for item in items)
    examples = tuple(tuple(np.asarray(a, dtype=float).ravel() for a in item[2]) for item in items)

    stem = f"rotoropt_{what.replace('-', '_')}"
    title = f"{model.vehicle.name} ({model.n_rotors} rotors): {what}"
    command = f"cc -O2 -std=c99 -o example main.c {stem}.c -lm"
    texts = {
        "main.c": main_c(stem, title, signatures, examples, command),
        "Makefile": makefile(stem),
        "README.txt": readme(title, stem, signatures, command),
    }
    files = _write_export(out_dir, stem, title, functions, signatures, texts)
    return ExportResult(
        directory=out_dir,
        what=what,
        vehicle=model.vehicle.name,
        files=files,
        signatures=signatures,
        functions=functions,
        example_inputs=examples,
        build_command=command,
    )


def _check_arguments(what: str, dt, gains) -> None:
    if what not in EXPORT_KINDS:
        raise ExportError(f"what = {what!r}: choose one of {', '.join(EXPORT_KINDS)}")
    if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
        raise ExportError(f"dt = {dt!r}: the physics step must be a positive time in seconds")
    if gains is not None and what == "dynamics":
        raise ExportError("gains apply to the closed-loop and controller exports, not dynamics")


def _exportable_model(vehicle) -> Model:
    model = resolve_model(vehicle)
    if model.symbol is not ca.SX:
        raise ExportError(
            f"{model.vehicle.name} uses blade-element rotors, whose inflow rootfinder CasADi "
            "cannot generate as C; export a vehicle with quadratic propellers"
        )
    return model


def _export_functions(model: Model, what: str, gains, motors: bool, dt: float, integrator):
    """The (Function, FunctionSignature, example inputs) triples of one export kind."""
    if what == "dynamics":
        return dynamics_functions(model, motors, dt, as_tableau(integrator or "rk4"))
    pid = _resolve_gains(model, gains, dt)
    if what == "closed-loop":
        return closed_loop_functions(model, pid, motors, dt, as_tableau(integrator or "heun"))
    return controller_functions(model, pid, motors, dt)


def _write_export(out_dir: Path, stem: str, title: str, functions, signatures, texts):
    """Generate the C source and header and write them with ``texts`` into ``out_dir``."""

    def build(staging: Path) -> list[str]:
        generator = ca.CodeGenerator(f"{stem}.c", {"with_header": True})
        for function in functions:
            generator.add(function)
        generator.generate(f"{staging}/")
        header = staging / f"{stem}.h"
        header.write_text(header_comment(title, signatures) + header.read_text())
        for name, text in texts.items():
            (staging / name).write_text(text)
        return [f"{stem}.c", f"{stem}.h", *texts]

    # Built in a staging folder and moved in at the end: a failure leaves out_dir as it was.
    return replace_into(out_dir, build)
