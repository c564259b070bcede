"""The four controllers of the comparison, and the timing of the compiled PID alone.

- ``pid``: the cascaded PID with :func:`rotoropt.default_gains`.
- ``pid_tuned``: the same PID with tuned gains: ``<preset>-tuned.toml`` from a gains
  folder (``studies/gains`` by default, written by ``studies/tune_pid.py``) or, when
  there is none, :func:`rotoropt.tune_pid` run here with a modest setting.
- ``lmpc``: :class:`rotoropt.LinearMpc` with its defaults (N = 20 at 50 Hz).
- ``nmpc``: :class:`rotoropt.NonlinearMpc`, real-time iteration, same defaults.

The built-in PID runs inside one compiled ``mapaccum`` with the plant, so ``fly``
cannot time it step by step. :func:`time_pid_steps` therefore rebuilds one outer
period of the controller alone (one position/velocity update and
``inner_rate / outer_rate`` attitude/rate/allocation updates, no physics), compiles it
like ``fly`` does, and times each call along the flown trajectory through a
preallocated buffer (the same calling route the MPCs use for their CasADi parts).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

import rotoropt
from rotoropt.codegen import BufferedFunction, compiled_or_vm
from rotoropt.pid import controller_state_size
from rotoropt.sim import ClosedLoop, initial_controller_state

__all__ = [
    "CONTROLLERS",
    "ControllerSpec",
    "GainsSource",
    "TunedGains",
    "pid_period_function",
    "time_pid_steps",
]

# Modest tuning when no gains file exists: a few ipopt iterations on 3 s scenarios.
_TUNE_OPTIONS = {"max_iter": 8, "duration": 3.0}


@dataclass(frozen=True)
class ControllerSpec:
    """A controller of the comparison."""

    key: str
    label: str
    kind: str
    """``"pid"`` (built-in, compiled with the plant) or ``"python"`` (an MPC object)."""
    handles_rotor_health: bool
    """Whether the controller uses the rotor-health signal of ``fly`` (fault detection)."""


CONTROLLERS = (
    ControllerSpec("pid", "PID (default gains)", "pid", True),
    ControllerSpec("pid_tuned", "PID (tuned gains)", "pid", True),
    ControllerSpec("lmpc", "linear MPC", "python", True),
    ControllerSpec("nmpc", "nonlinear MPC (RTI)", "python", True),
)


@dataclass(frozen=True)
class GainsSource:
    """Where a PID's gains came from (reported with the results)."""

    gains: rotoropt.PidGains
    origin: str
    """``"default"``, ``"file"``, ``"tuned here"`` or ``"tuning failed"`` (no feasible
    gains: the tuned PID is not flown)."""
    detail: str
    """The file path, or the tuner's message and wall time."""


class TunedGains:
    """Tuned gains per preset: from ``<folder>/<preset>-tuned.toml`` or tuned once here.

    ``progress`` receives one line of text per event (the library never prints).
    """

    def __init__(
        self,
        folders: tuple[Path, ...],
        *,
        allow_tuning: bool = True,
        progress: Callable[[str], None] | None = None,
    ) -> None:
        self.folders = folders
        self.allow_tuning = allow_tuning
        self._progress = progress or (lambda text: None)
        self._cache: dict[str, GainsSource | None] = {}

    def file_for(self, preset: str) -> Path | None:
        """The first ``<preset>-tuned.toml`` found in the folders, if any."""
        for folder in self.folders:
            path = Path(folder) / f"{preset}-tuned.toml"
            if path.is_file():
                return path
        return None

    def get(self, vehicle: rotoropt.Vehicle, preset: str) -> GainsSource | None:
        """Tuned gains for ``preset`` (flown on ``vehicle``), or ``None`` if unavailable."""
        if preset in self._cache:
            return self._cache[preset]
        path = self.file_for(preset)
        source: GainsSource | None
        if path is not None:
            gains = rotoropt.pid.load_gains(path, base=rotoropt.default_gains(vehicle))
            source = GainsSource(gains, "file", _shown(path))
        elif self.allow_tuning:
            preset_vehicle = rotoropt.load_vehicle(preset)
            self._progress(f"no {preset}-tuned.toml: tuning the PID here ({_TUNE_OPTIONS})")
            result = rotoropt.tune_pid(preset_vehicle, **_TUNE_OPTIONS)
            detail = (
                f"rotoropt.tune_pid({preset!r}, max_iter={_TUNE_OPTIONS['max_iter']}, "
                f"duration={_TUNE_OPTIONS['duration']}) in {result.wall_time:.0f} s: "
                f"cost {result.initial_cost:.4g} -> {result.cost:.4g}; {result.message}"
            )
            self._progress(detail)
            origin = "tuned here" if result.feasible else "tuning failed"
            source = GainsSource(result.gains, origin, detail)
        else:
            source = None
        self._cache[preset] = source
        return source


def _shown(path: Path) -> str:
    """``path`` relative to the working directory when it lies below it."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def pid_period_function(model: rotoropt.Model, gains: rotoropt.PidGains) -> ca.Function:
    """One outer period of the cascaded PID alone (no plant), as ``fly`` runs it.

    ``(measured[12 m], xc, ref[11], gains, p_ctrl, health[n]) -> (xc_next, omega_cmd[n m])``
    with ``m = inner_rate / outer_rate`` inner updates, each with its own measurement.
    """
    n = model.n_rotors
    # The controller pieces of the closed loop itself (dt only sets the inner period here).
    loop = ClosedLoop.for_gains(model, gains, dt=1.0 / gains.inner_rate, log=False)
    m = loop.inner_per_outer
    measured = ca.SX.sym("measured", 12 * m)
    xc = ca.SX.sym("xc", controller_state_size(n))
    ref = ca.SX.sym("ref", 11)
    g = ca.SX.sym("gains", len(gains.values))
    pc = ca.SX.sym("p_ctrl", len(model.parameters.names))
    health = ca.SX.sym("health", n)
    state = loop.outer(measured[:12], ref, g, pc, xc).state
    commands = []
    for j in range(m):
        inner = loop.inner(measured[12 * j : 12 * (j + 1)], state, g, pc, health)
        state = inner.state
        commands.append(inner.omega_cmd)
    return ca.Function(
        f"pid_alone_{n}r",
        [measured, xc, ref, g, pc, health],
        [state, ca.vertcat(*commands)],
        ["measured", "xc", "ref", "gains", "p_ctrl", "health"],
        ["xc_next", "omega_cmd"],
    )


def time_pid_steps(
    model: rotoropt.Model, gains: rotoropt.PidGains, result, *, dt: float, health=None
) -> np.ndarray:
    """Wall time (s) of each outer period of the compiled PID alone along a flight.

    ``health`` (periods, n): the rotor health per outer period (healthy by default).

    The controller is driven by the flight's own states (at the inner update times)
    and reference rows and carries its own state forward. Each entry is one call
    (Python call overhead through a preallocated buffer included).
    """
    function = pid_period_function(model, gains)
    buffered = BufferedFunction(compiled_or_vm(function, None)[0])
    loop = ClosedLoop.for_gains(model, gains, dt=dt, motors=True, log=True)
    per_outer, per_inner = loop.steps, loop.steps_per_inner
    m = loop.inner_per_outer
    hover = rotoropt.analysis.hover_rotor_speeds(model)
    n_periods = (len(result.time) - 1) // per_outer
    xc = initial_controller_state(loop, result.state[0, :12], result.reference[0], hover)
    health = np.ones((n_periods, model.n_rotors)) if health is None else health
    g, pc = gains.vector(), model.parameters.values
    times = np.empty(n_periods)
    for k in range(n_periods):
        rows = k * per_outer + per_inner * np.arange(m)
        measured = result.state[rows, :12].ravel()
        start = time.perf_counter()
        out = buffered(measured, xc, result.reference[k * per_outer], g, pc, health[k])
        times[k] = time.perf_counter() - start
        xc = out[0].copy()
    return times
