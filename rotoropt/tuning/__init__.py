"""Layer 7: the cascaded PID's gains tuned by optimisation on the nonlinear closed loop:
:func:`tune_pid` and its :class:`TuningResult`; :func:`tune_derivative_free`, the
derivative-free baseline. See docs/tuning.md.
"""

from ._baseline import BaselineResult as BaselineResult
from ._baseline import tune_derivative_free as tune_derivative_free
from ._tune import TuningResult as TuningResult
from ._tune import tune_pid as tune_pid

__all__ = ["BaselineResult", "TuningResult", "tune_derivative_free", "tune_pid"]
