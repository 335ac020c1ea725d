"""Arc length ``s(t)``: adaptive Gauss–Legendre quadrature, ODE solves and lookup tables.

The ODE measurement (``method="ode"``) runs torcharc's own batched per-element
Dormand–Prince by default (``backend="torchdiffeq"`` for torchdiffeq's solvers). The public
``torcharc.arc_length`` lives above the method configs, in ``torcharc.entry``.
"""

from .pieces import piece_edges
from .ragged import RaggedArcLengthTable
from .table import ArcLengthTable

__all__ = ["ArcLengthTable", "RaggedArcLengthTable", "piece_edges"]
