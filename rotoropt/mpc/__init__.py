"""Layer 5: model predictive control: :class:`LinearMpc` (condensed QP about hover) and
:class:`NonlinearMpc` (real-time iteration on the full model), configured by
:class:`MpcConfig` and :class:`MpcWeights`; per-step answers :class:`MpcStep` and flight
counters :class:`MpcStatistics`. :class:`CondensedQp` is the linear MPC's QP as data
(``LinearMpc.qp``) and :class:`QpAnswer` one solve of it (``LinearMpc.solve_qp``). See
docs/mpc.md.
"""

from ._config import MpcConfig as MpcConfig
from ._config import MpcWeights as MpcWeights
from ._linear import LinearMpc as LinearMpc
from ._nonlinear import NonlinearMpc as NonlinearMpc
from ._problem import CondensedQp as CondensedQp
from ._qp import QpAnswer as QpAnswer
from ._records import MpcStatistics as MpcStatistics
from ._records import MpcStep as MpcStep

__all__ = [
    "CondensedQp",
    "LinearMpc",
    "MpcConfig",
    "MpcStatistics",
    "MpcStep",
    "MpcWeights",
    "NonlinearMpc",
    "QpAnswer",
]
