"""torcharc: arc-length reparametrisation of parametric curves in PyTorch.

Curves are ``torch.nn.Module`` s; arc length, its inverse and constant-speed sampling work
on batches of curves, on any device, with gradients.
"""

__version__ = "0.1.0"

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
    "__version__",
]
