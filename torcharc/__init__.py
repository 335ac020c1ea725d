"""torcharc: arc-length reparametrisation of parametric curves in PyTorch.

Curves are ``torch.nn.Module`` s; arc length, its inverse and constant-speed sampling work
on batches of curves, on any device, with gradients.

The core is here at the top level: the curve families, ``arc_length``, ``ArcLengthTable``,
``invert``, ``reparametrize``, ``sample_constant_speed`` and the main motion types. Each
other name has one home: ``torcharc.geometry`` (tangents, curvature, frames, closest points,
rotations), ``torcharc.diagnostics`` (speed measurements, method comparisons),
``torcharc.methods`` (method configs), ``torcharc.losses``, ``torcharc.motion`` and
``torcharc.io`` (SVG, font and glTF files).
"""

__version__ = "0.1.0"

from . import diagnostics, geometry, io, losses, methods, motion
from .arclength import ArcLengthTable, RaggedArcLengthTable
from .collection import sample_collection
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
    RaggedCurve,
    RationalBezierSpline,
)
from .entry import arc_length, invert
from .motion import (
    Animation,
    Checkpoints,
    ConstantSpeed,
    DistanceKeyed,
    Ease,
    FixedDuration,
    Markers,
    PiecewiseLinearSpeed,
    SpeedFunction,
    SpeedProfile,
    Timeline,
    Trapezoid,
    animate,
    random_camera_paths,
)
from .reparam import (
    ArcLengthCurve,
    ConstantSpeedSamples,
    PackedSamples,
    reparametrize,
    sample_constant_speed,
)

__all__ = [
    "Arc",
    "ArcLengthCurve",
    "ArcLengthTable",
    "ConstantSpeedSamples",
    "PackedSamples",
    "arc_length",
    "invert",
    "losses",
    "methods",
    "reparametrize",
    "sample_constant_speed",
    "sample_collection",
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
    "RaggedArcLengthTable",
    "RaggedCurve",
    "RationalBezierSpline",
    "Animation",
    "Checkpoints",
    "ConstantSpeed",
    "DistanceKeyed",
    "Ease",
    "FixedDuration",
    "Markers",
    "PiecewiseLinearSpeed",
    "SpeedFunction",
    "SpeedProfile",
    "Timeline",
    "Trapezoid",
    "animate",
    "random_camera_paths",
    "diagnostics",
    "io",
    "geometry",
    "motion",
    "__version__",
]
