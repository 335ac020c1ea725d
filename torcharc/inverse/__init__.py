"""The inverse ``t(s)``: table lookup, ODE ``dt/ds = 1/‖P'‖``, and safeguarded Newton."""

from .api import invert

__all__ = ["invert"]
