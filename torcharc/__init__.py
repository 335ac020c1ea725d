"""torcharc: arc-length reparametrisation of parametric curves in PyTorch.

Curves are ``torch.nn.Module`` s; arc length, its inverse and constant-speed sampling work
on batches of curves, on any device, with gradients.
"""

__version__ = "0.1.0"

from . import methods
from .arclength import ArcLengthTable, arc_length
from .curves import (
    Arc,
    Bezier,
    BezierSpline,
    BSpline,
    CatmullRom,
    Circle,
    ControlPointCurve,
    Curve,
    FunctionCurve,
    Helix,
    Hermite,
    MLPCurve,
    PiecewiseBezier,
    Polyline,
)
from .inverse import compare_inversions, invert
from .reparam import ArcLengthCurve, ConstantSpeedSamples, reparametrize, sample_constant_speed

__all__ = [
    "Arc",
    "ArcLengthCurve",
    "ArcLengthTable",
    "ConstantSpeedSamples",
    "arc_length",
    "compare_inversions",
    "invert",
    "methods",
    "reparametrize",
    "sample_constant_speed",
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
    "__version__",
]
