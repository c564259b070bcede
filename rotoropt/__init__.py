"""rotoropt: modelling, analysis and control of multicopters on one symbolic CasADi model.

The top level holds the core workflow; everything else lives in the subpackage of its layer
(each layer imports only from the layers below it, which CI checks with import-linter):

==================  =====  ==============================================================
``errors``          L0     the exceptions, all derived from :class:`RotoroptError`
``physics``         L1     pure CasADi blocks: frames, rigid body, propeller, motor, aero
``vehicle``         L2     :class:`Vehicle` and its parts, vehicle files, presets
``model``           L3     :class:`Model`, integrators, :func:`simulate`, the state layout
``analysis``        L4     :func:`trim`, :func:`linearize`, :func:`modes`, allocation, ACAI
``references``      L4     hold, step, waypoints, circle, figure-eight, helix, min-snap
``disturbances``    L4     wind, gusts, turbulence, rotor faults, mismatch, sensor noise
``pid``             L5     the cascaded PID's gains and its robustness margins
``mpc``             L5     :class:`LinearMpc`, :class:`NonlinearMpc`, :class:`MpcConfig`
``sim``             L6     :func:`fly`, :func:`fly_batch`, results, metrics
``tuning``          L7     :func:`tune_pid`
``export``          L7     :func:`export_c`: self-contained C code
``identification``  L7     :func:`identify`: fit vehicle parameters to flight logs
``plotting``        L8     matplotlib figures
==================  =====  ==============================================================

Conventions (NED/FRD, ZYX Euler angles, state order, signs) are in ``docs/conventions.md``;
the command line is ``rotoropt --help``. Names that used to live at the top level (such as
``rotoropt.circle``) still work for this release, with a :class:`DeprecationWarning` that
names their new home (``rotoropt.references.circle``).
"""

from __future__ import annotations

import importlib
import warnings
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

# Everything is imported on first use (PEP 562 module __getattr__), so `import rotoropt`
# costs milliseconds instead of the seconds that CasADi, scipy.signal, python-control and
# matplotlib take together.
_SUBPACKAGES = (
    "codegen",
    "errors",
    "files",
    "physics",
    "vehicle",
    "model",
    "analysis",
    "references",
    "disturbances",
    "pid",
    "mpc",
    "sim",
    "tuning",
    "export",
    "identification",
    "plotting",
)

# The core workflow: name -> the subpackage that defines it.
_NAMES = {
    "load_vehicle": "vehicle",
    "Vehicle": "vehicle",
    "preset_names": "vehicle",
    "Model": "model",
    "simulate": "model",
    "trim": "analysis",
    "linearize": "analysis",
    "modes": "analysis",
    "Disturbances": "disturbances",
    "PidGains": "pid",
    "default_gains": "pid",
    "LinearMpc": "mpc",
    "NonlinearMpc": "mpc",
    "MpcConfig": "mpc",
    "fly": "sim",
    "fly_batch": "sim",
    "FlightResult": "sim",
    "tune_pid": "tuning",
    "export_c": "export",
    "identify": "identification",
    "RotoroptError": "errors",
}

# Former top-level names: name -> (subpackage, name there). Removed in the next release.
_DEPRECATED = {
    "Aero": ("vehicle", "Aero"),
    "Allocation": ("analysis", "Allocation"),
    "AllocationError": ("errors", "AllocationError"),
    "BatchResult": ("sim", "BatchResult"),
    "BladeGeometry": ("vehicle", "BladeGeometry"),
    "ButcherTableau": ("model", "ButcherTableau"),
    "CompileError": ("errors", "CompileError"),
    "Controllability": ("analysis", "Controllability"),
    "Controller": ("sim", "Controller"),
    "DisturbanceSamples": ("disturbances", "DisturbanceSamples"),
    "EULER": ("model", "EULER"),
    "ExportError": ("errors", "ExportError"),
    "ExportResult": ("export", "ExportResult"),
    "FlightCondition": ("analysis", "FlightCondition"),
    "FlightMetrics": ("sim", "FlightMetrics"),
    "GainLayout": ("pid", "GainLayout"),
    "GainsError": ("errors", "GainsError"),
    "GimbalLockError": ("errors", "GimbalLockError"),
    "Gust": ("disturbances", "Gust"),
    "HEUN": ("model", "HEUN"),
    "ImplausibleGainsWarning": ("errors", "ImplausibleGainsWarning"),
    "ImplausibleVehicleWarning": ("errors", "ImplausibleVehicleWarning"),
    "Mismatch": ("disturbances", "Mismatch"),
    "Mode": ("analysis", "Mode"),
    "Motor": ("vehicle", "Motor"),
    "MpcStatistics": ("mpc", "MpcStatistics"),
    "MpcStep": ("mpc", "MpcStep"),
    "MpcWeights": ("mpc", "MpcWeights"),
    "NonEquilibriumWarning": ("errors", "NonEquilibriumWarning"),
    "Propeller": ("vehicle", "Propeller"),
    "REFERENCE_FIELDS": ("references", "REFERENCE_FIELDS"),
    "RK3": ("model", "RK3"),
    "RK4": ("model", "RK4"),
    "ReferenceSamples": ("references", "ReferenceSamples"),
    "Rotor": ("vehicle", "Rotor"),
    "RotorFailure": ("analysis", "FailureAuthority"),
    "RotorFault": ("disturbances", "RotorFault"),
    "STATE_NAMES": ("model", "STATE_NAMES"),
    "SensorNoise": ("disturbances", "SensorNoise"),
    "SimulationError": ("errors", "SimulationError"),
    "SimulationResult": ("model", "SimulationResult"),
    "TrajectoryError": ("errors", "TrajectoryError"),
    "Trim": ("analysis", "Trim"),
    "TrimError": ("errors", "TrimError"),
    "Trimmer": ("analysis", "Trimmer"),
    "TuningResult": ("tuning", "TuningResult"),
    "Turbulence": ("disturbances", "Turbulence"),
    "VehicleError": ("errors", "VehicleError"),
    "WRENCH_NAMES": ("analysis", "WRENCH_NAMES"),
    "acai": ("analysis", "acai"),
    "allocate": ("analysis", "allocate"),
    "allocation_inverse": ("analysis", "allocation_inverse"),
    "circle": ("references", "circle"),
    "controllability": ("analysis", "controllability"),
    "cvodes_step": ("model", "cvodes_step"),
    "explicit_rk_step": ("model", "explicit_rk_step"),
    "failure_analysis": ("analysis", "failure_analysis"),
    "figure_eight": ("references", "figure_eight"),
    "flight_metrics": ("sim", "flight_metrics"),
    "helix": ("references", "helix"),
    "hold": ("references", "hold"),
    "hover_rotor_speeds": ("analysis", "hover_rotor_speeds"),
    "load_gains": ("pid", "load_gains"),
    "min_snap": ("references", "min_snap"),
    "motor_time_constants": ("analysis", "motor_time_constants"),
    "save_gains": ("pid", "save_gains"),
    "step": ("references", "step"),
    "thrust_allocation": ("analysis", "thrust_allocation"),
    "vehicle_from_dict": ("vehicle", "vehicle_from_dict"),
    "waypoints": ("references", "waypoints"),
}

__all__ = sorted([*_SUBPACKAGES, *_NAMES, "__version__"])


def __getattr__(name: str) -> Any:
    if name in _NAMES:
        value = getattr(importlib.import_module(f"rotoropt.{_NAMES[name]}"), name)
    elif name in _SUBPACKAGES:
        value = importlib.import_module(f"rotoropt.{name}")
    elif name in _DEPRECATED:
        package, new_name = _DEPRECATED[name]
        warnings.warn(
            f"rotoropt.{name} is deprecated and will be removed in the next release; "
            f"use rotoropt.{package}.{new_name}",
            DeprecationWarning,
            stacklevel=2,
        )
        return getattr(importlib.import_module(f"rotoropt.{package}"), new_name)
    else:
        raise AttributeError(f"module 'rotoropt' has no attribute {name!r}")
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})


if TYPE_CHECKING:  # static analysers and IDEs see the real imports
    from rotoropt import analysis as analysis
    from rotoropt import disturbances as disturbances
    from rotoropt import errors as errors
    from rotoropt import export as export
    from rotoropt import identification as identification
    from rotoropt import model as model
    from rotoropt import mpc as mpc
    from rotoropt import physics as physics
    from rotoropt import pid as pid
    from rotoropt import plotting as plotting
    from rotoropt import references as references
    from rotoropt import sim as sim
    from rotoropt import tuning as tuning
    from rotoropt import vehicle as vehicle
    from rotoropt.analysis import linearize as linearize
    from rotoropt.analysis import modes as modes
    from rotoropt.analysis import trim as trim
    from rotoropt.disturbances import Disturbances as Disturbances
    from rotoropt.errors import RotoroptError as RotoroptError
    from rotoropt.export import export_c as export_c
    from rotoropt.identification import identify as identify
    from rotoropt.model import Model as Model
    from rotoropt.model import simulate as simulate
    from rotoropt.mpc import LinearMpc as LinearMpc
    from rotoropt.mpc import MpcConfig as MpcConfig
    from rotoropt.mpc import NonlinearMpc as NonlinearMpc
    from rotoropt.pid import PidGains as PidGains
    from rotoropt.pid import default_gains as default_gains
    from rotoropt.sim import FlightResult as FlightResult
    from rotoropt.sim import fly as fly
    from rotoropt.sim import fly_batch as fly_batch
    from rotoropt.tuning import tune_pid as tune_pid
    from rotoropt.vehicle import Vehicle as Vehicle
    from rotoropt.vehicle import load_vehicle as load_vehicle
    from rotoropt.vehicle import preset_names as preset_names
