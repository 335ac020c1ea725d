"""The inverse ``t(s)``: table lookup, ODE ``dt/ds = 1/‖P'‖``, and safeguarded Newton."""

from .api import invert
from .compare import compare_inversions

__all__ = ["compare_inversions", "invert"]
