"""Motion along curves: speed profiles, distance-keyed data and batched animation.

The main types are re-exported at the top level (``torcharc.animate``,
``torcharc.ConstantSpeed``, ...). Frames and closest points live in ``torcharc.geometry``,
speed measurements in ``torcharc.diagnostics``, file formats in ``torcharc.io``.
"""

from .animation import Animation, animate, random_camera_paths
from .keyed import DistanceKeyed, Markers
from .profiles import (
    LOOP_MODES,
    Checkpoints,
    ConstantSpeed,
    Ease,
    FixedDuration,
    PiecewiseLinearSpeed,
    SpeedFunction,
    SpeedProfile,
    Timeline,
    Trapezoid,
    wrap_distance,
)

__all__ = [
    "LOOP_MODES",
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
    "wrap_distance",
]
