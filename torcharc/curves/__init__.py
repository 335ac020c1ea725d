"""Curve families. Each is a ``torch.nn.Module`` subclass of [`Curve`][torcharc.Curve]."""

from .analytic import Arc, Circle, Helix
from .base import ControlPointCurve, Curve
from .bezier import Bezier, BezierSpline, PiecewiseBezier
from .bspline import BSpline
from .catmull_rom import CatmullRom
from .function import FunctionCurve
from .hermite import Hermite
from .neural import MLPCurve
from .polyline import Polyline
from .ragged import RaggedCurve
from .rational import RationalBezierSpline

__all__ = [
    "Arc",
    "Bezier",
    "BezierSpline",
    "BSpline",
    "CatmullRom",
    "Circle",
    "ControlPointCurve",
    "Curve",
    "FunctionCurve",
    "Helix",
    "Hermite",
    "MLPCurve",
    "PiecewiseBezier",
    "Polyline",
    "RaggedCurve",
    "RationalBezierSpline",
]
