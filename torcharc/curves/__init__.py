"""Curve families. Each is a ``torch.nn.Module`` subclass of :class:`Curve`."""

from .analytic import Arc, Circle, Helix
from .base import ControlPointCurve, Curve
from .bezier import Bezier, BezierSpline, PiecewiseBezier

__all__ = [
    "Arc",
    "Bezier",
    "BezierSpline",
    "Circle",
    "ControlPointCurve",
    "Curve",
    "Helix",
    "PiecewiseBezier",
]
