"""Layer 5: the cascaded PID: gains, the control law with its allocation, and its margins.

:class:`PidGains`, :class:`GainLayout`, :data:`GAIN_NAMES`, :func:`default_gains`,
:func:`load_gains`, :func:`save_gains`; robustness of the closed cascade at the plant input
(:func:`input_margins`, :class:`InputMargins`) and per loop (:func:`loop_margins`,
:class:`LoopMargins`).
"""

from ._gains import GAIN_NAMES as GAIN_NAMES
from ._gains import GainLayout as GainLayout
from ._gains import PidGains as PidGains
from ._gains import default_gains as default_gains
from ._gains_file import load_gains as load_gains
from ._gains_file import save_gains as save_gains
from ._law import controller_state_size as controller_state_size
from ._margins import LoopMargins as LoopMargins
from ._margins import loop_margins as loop_margins
from ._margins import loop_responses as loop_responses
from ._margins_input import InputMargins as InputMargins
from ._margins_input import input_margins as input_margins

__all__ = [
    "GAIN_NAMES",
    "GainLayout",
    "InputMargins",
    "LoopMargins",
    "PidGains",
    "controller_state_size",
    "default_gains",
    "input_margins",
    "load_gains",
    "loop_margins",
    "loop_responses",
    "save_gains",
]
