"""Layer 4: what the world does to a flight: wind, gusts, Dryden turbulence, rotor faults,
model mismatch and sensor noise, collected in one :class:`Disturbances`.

See docs/references-and-disturbances.md.
"""

from ._models import Disturbances as Disturbances
from ._models import DisturbanceSamples as DisturbanceSamples
from ._models import Gust as Gust
from ._models import Mismatch as Mismatch
from ._models import RotorFault as RotorFault
from ._models import SensorNoise as SensorNoise
from ._models import Turbulence as Turbulence

__all__ = [
    "DisturbanceSamples",
    "Disturbances",
    "Gust",
    "Mismatch",
    "RotorFault",
    "SensorNoise",
    "Turbulence",
]
