"""System identification: fit a vehicle's parameters to flight logs with the same model.

:func:`identify`
    Multiple-shooting least squares over a flight log (Levenberg-Marquardt on the exact
    CasADi derivatives of the model's parametric Functions), returning an
    :class:`IdentificationResult`: the identified Vehicle (``save`` writes it as a vehicle
    file), standard errors and correlations, an :class:`Identifiability` report and the
    residuals per signal (``plot``).
:class:`FlightLog`, :func:`read_log`, :func:`read_csv`, :func:`read_mapped_csv`,
:func:`read_ulog`, :func:`log_from_flight`, :func:`resample`
    Logs: rotoropt's CSV, any CSV through a column mapping, PX4 ULog (extra ``ulog``),
    signals at different rates aligned on one grid.
:func:`excitation`, :func:`expected_errors`
    Experiment design: a multisine reference within tilt and thrust limits, and the
    standard errors a flight along it would give (Fisher information), before flying.
:func:`vehicle_toml`
    A Vehicle as vehicle-file text (the same as :func:`rotoropt.vehicle.vehicle_toml`).
"""

from rotoropt.vehicle._writer import vehicle_toml as vehicle_toml

from ._excitation import Multisine as Multisine
from ._excitation import excitation as excitation
from ._excitation import expected_errors as expected_errors
from ._identify import identify as identify
from ._log import FlightLog as FlightLog
from ._log import resample as resample
from ._readers import log_from_flight as log_from_flight
from ._readers import read_csv as read_csv
from ._readers import read_log as read_log
from ._readers import read_mapped_csv as read_mapped_csv
from ._result import Identifiability as Identifiability
from ._result import IdentificationResult as IdentificationResult
from ._ulog import read_ulog as read_ulog
from ._unknowns import FITTABLE as FITTABLE

__all__ = [
    "FITTABLE",
    "Multisine",
    "excitation",
    "expected_errors",
    "FlightLog",
    "Identifiability",
    "IdentificationResult",
    "identify",
    "log_from_flight",
    "read_csv",
    "read_log",
    "read_mapped_csv",
    "read_ulog",
    "resample",
    "vehicle_toml",
]
