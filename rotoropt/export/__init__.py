"""Layer 7: self-contained C code of the dynamics, the closed loop or the controller:
:func:`export_c`, :class:`ExportResult`, :data:`EXPORT_KINDS`. See docs/c-export.md.
"""

from ._c_code import EXPORT_KINDS as EXPORT_KINDS
from ._c_code import ExportResult as ExportResult
from ._c_code import export_c as export_c

__all__ = ["EXPORT_KINDS", "ExportResult", "export_c"]
