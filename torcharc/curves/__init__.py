"""Curve families. Each is a ``torch.nn.Module`` subclass of :class:`Curve`."""

from .analytic import Arc, Circle, Helix
from .base import ControlPointCurve, Curve
from .bezier import Bezier, BezierSpline, PiecewiseBezier
from .catmull_rom import CatmullRom
from .hermite import Hermite
from .polyline import Polyline

__all__ = [
    "Arc",
    "Bezier",
    "BezierSpline",
    "CatmullRom",
    "Circle",
    "ControlPointCurve",
    "Curve",
    "Helix",
    "Hermite",
    "PiecewiseBezier",
    "Polyline",
]
