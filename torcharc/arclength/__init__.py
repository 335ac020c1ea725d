"""Arc length ``s(t)``: adaptive Gauss–Legendre quadrature, torchdiffeq, and lookup tables."""

from .api import arc_length
from .pieces import piece_edges
from .ragged import RaggedArcLengthTable
from .table import ArcLengthTable

__all__ = ["ArcLengthTable", "RaggedArcLengthTable", "arc_length", "piece_edges"]
