"""Layer 3: the symbolic model of a vehicle, its integrators and open-loop simulation.

:class:`Model` holds the named CasADi Functions (``dynamics``, ``dynamics_motors``, their
``_wind`` and ``_param`` forms, ``wrench``, ``electrical``, ...); :func:`as_model` turns any
of the four ways to name a vehicle (preset name, file path, :class:`~rotoropt.vehicle.Vehicle`,
:class:`Model`) into a Model, built once per Vehicle. Integrators: :class:`ButcherTableau`
(:data:`EULER`, :data:`HEUN`, :data:`RK3`, :data:`RK4`), :func:`explicit_rk_step`,
:func:`cvodes_step`; :func:`simulate` and :class:`SimulationResult`. :data:`STATE_NAMES` and
the named slices (:data:`POSITION`, :data:`VELOCITY`, :data:`ATTITUDE`, :data:`RATES`,
:data:`ROTOR_SPEEDS`) and indices (:data:`PHI`, :data:`THETA`, :data:`PSI`) give the state
order of docs/conventions.md.
"""

from rotoropt.physics._rigid_body import ATTITUDE as ATTITUDE
from rotoropt.physics._rigid_body import N_BODY_STATES as N_BODY_STATES
from rotoropt.physics._rigid_body import PHI as PHI
from rotoropt.physics._rigid_body import POSITION as POSITION
from rotoropt.physics._rigid_body import PSI as PSI
from rotoropt.physics._rigid_body import RATES as RATES
from rotoropt.physics._rigid_body import ROTOR_SPEEDS as ROTOR_SPEEDS
from rotoropt.physics._rigid_body import STATE_NAMES as STATE_NAMES
from rotoropt.physics._rigid_body import STATE_UNITS as STATE_UNITS
from rotoropt.physics._rigid_body import THETA as THETA
from rotoropt.physics._rigid_body import VELOCITY as VELOCITY

from ._integrators import EULER as EULER
from ._integrators import HEUN as HEUN
from ._integrators import INTEGRATORS as INTEGRATORS
from ._integrators import RK3 as RK3
from ._integrators import RK4 as RK4
from ._integrators import ButcherTableau as ButcherTableau
from ._integrators import cvodes_step as cvodes_step
from ._integrators import explicit_rk_step as explicit_rk_step
from ._model import Model as Model
from ._parameters import ModelParameters as ModelParameters
from ._parameters import parameter_layout as parameter_layout
from ._resolve import as_model as as_model
from ._resolve import as_vehicle as as_vehicle
from ._resolve import clear_model_cache as clear_model_cache
from ._simulate import SimulationResult as SimulationResult
from ._simulate import simulate as simulate

__all__ = [
    "ATTITUDE",
    "EULER",
    "HEUN",
    "INTEGRATORS",
    "N_BODY_STATES",
    "PHI",
    "POSITION",
    "PSI",
    "RATES",
    "RK3",
    "RK4",
    "ROTOR_SPEEDS",
    "STATE_NAMES",
    "STATE_UNITS",
    "THETA",
    "VELOCITY",
    "ButcherTableau",
    "Model",
    "ModelParameters",
    "SimulationResult",
    "as_model",
    "as_vehicle",
    "clear_model_cache",
    "cvodes_step",
    "explicit_rk_step",
    "parameter_layout",
    "simulate",
]
