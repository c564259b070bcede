"""Layer 4: operating points and what they say about a vehicle.

Trim (:func:`trim`, :class:`Trim`, :class:`Trimmer`, :class:`FlightCondition`), exact
linearisation into python-control (:func:`linearize`, :data:`WRENCH_NAMES`), modes and
controllability (:func:`modes`, :class:`Mode`, :func:`controllability`,
:class:`Controllability`, :func:`motor_time_constants`), control allocation
(:func:`allocate`, :class:`Allocation`, :func:`allocation_inverse`,
:func:`hover_rotor_speeds`), rotor-failure authority (:func:`acai`,
:func:`failure_analysis`, :class:`FailureAuthority`, :func:`thrust_allocation`) and the hover
:func:`figure_of_merit`.
"""

from ._acai import FailureAuthority as FailureAuthority
from ._acai import acai as acai
from ._acai import failure_analysis as failure_analysis
from ._acai import thrust_allocation as thrust_allocation
from ._allocation import Allocation as Allocation
from ._allocation import allocate as allocate
from ._allocation import allocation_inverse as allocation_inverse
from ._allocation import hover_rotor_speeds as hover_rotor_speeds
from ._figure_of_merit import figure_of_merit as figure_of_merit
from ._linearise import WRENCH_NAMES as WRENCH_NAMES
from ._linearise import linearize as linearize
from ._modes import Controllability as Controllability
from ._modes import Mode as Mode
from ._modes import controllability as controllability
from ._modes import modes as modes
from ._modes import motor_time_constants as motor_time_constants
from ._trim import FlightCondition as FlightCondition
from ._trim import Trim as Trim
from ._trim import Trimmer as Trimmer
from ._trim import trim as trim

__all__ = [
    "WRENCH_NAMES",
    "Allocation",
    "Controllability",
    "FailureAuthority",
    "FlightCondition",
    "Mode",
    "Trim",
    "Trimmer",
    "acai",
    "allocate",
    "allocation_inverse",
    "controllability",
    "failure_analysis",
    "figure_of_merit",
    "hover_rotor_speeds",
    "linearize",
    "modes",
    "motor_time_constants",
    "thrust_allocation",
    "trim",
]
