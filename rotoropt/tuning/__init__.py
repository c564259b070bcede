"""Layer 7: the cascaded PID's gains tuned by optimisation on the nonlinear closed loop:
:func:`tune_pid`, its settings :class:`TuningOptions` and its :class:`TuningResult`;
:func:`tune_derivative_free`, the derivative-free baseline; :func:`tuning_problem` (the NLP
itself) over :func:`default_scenarios` (:class:`Scenario`). See docs/tuning.md.
"""

from ._baseline import BaselineResult as BaselineResult
from ._baseline import tune_derivative_free as tune_derivative_free
from ._options import TuningOptions as TuningOptions
from ._scenarios import Scenario as Scenario
from ._scenarios import default_scenarios as default_scenarios
from ._tune import TuningResult as TuningResult
from ._tune import tune_pid as tune_pid
from ._tune import tuning_problem as tuning_problem

__all__ = [
    "BaselineResult",
    "Scenario",
    "TuningOptions",
    "TuningResult",
    "default_scenarios",
    "tune_derivative_free",
    "tune_pid",
    "tuning_problem",
]
