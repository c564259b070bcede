"""The exceptions rotoropt raises, one per kind of problem.

Each derives from :class:`ValueError` (bad input or an infeasible request) or
:class:`RuntimeError` (a run or solver that failed), so callers can catch the
family they care about.
"""

from __future__ import annotations


class RotoroptError(Exception):
    """The base of every exception rotoropt raises (``except rotoropt.RotoroptError``)."""


class VehicleError(RotoroptError, ValueError):
    """A vehicle description is invalid: the message names the file, key and value."""


class GimbalLockError(RotoroptError, ValueError):
    """An attitude with ``|theta|`` at or too close to ``pi/2``, where ZYX Euler angles fail."""


class SimulationError(RotoroptError, RuntimeError):
    """A simulation could not continue (gimbal lock, non-finite state); gives the time."""

    def __init__(self, message: str, *, time: float | None = None) -> None:
        super().__init__(message)
        self.time = time


class TrimError(RotoroptError, ValueError):
    """A requested operating point cannot be reached; the message gives the numbers."""


class AllocationError(RotoroptError, ValueError):
    """A wrench could not be allocated to the rotors."""


class TrajectoryError(RotoroptError, RuntimeError):
    """A reference trajectory could not be generated (e.g. its QP solver failed)."""


class NonEquilibriumWarning(UserWarning):
    """A linearisation at a point that is not an equilibrium; the message says how far off."""


class GainsError(RotoroptError, ValueError):
    """Controller gains are invalid: the message names the file, key and value."""


class CompileError(RotoroptError, RuntimeError):
    """The C compiler failed on generated code; the message holds its output."""


class ExportError(RotoroptError, ValueError):
    """A C export request is invalid (kind, output directory, time step, vehicle)."""


class ImplausibleVehicleWarning(UserWarning):
    """A vehicle value that is possible but outside what multicopters have (a likely typo
    or unit slip); the message gives the value and the range (docs/vehicle-files.md)."""


class ImplausibleGainsWarning(UserWarning):
    """A gain read from a file outside the plausible bounds of :class:`GainLayout`."""
