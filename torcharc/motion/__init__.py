"""Motion along curves: speed profiles, distance-keyed data, batched animation and export.

The main types are re-exported at the top level (``torcharc.animate``,
``torcharc.ConstantSpeed``, ...). Frames and closest points live in ``torcharc.geometry``,
speed measurements in ``torcharc.diagnostics``.
"""

from .animation import Animation, animate, random_camera_paths
from .export import (
    ANIMATION_SCHEMA,
    SAMPLES_SCHEMA,
    SCHEMA_VERSION,
    load_animation,
    load_samples,
    save_animation,
    save_samples,
)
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
    "ANIMATION_SCHEMA",
    "LOOP_MODES",
    "SAMPLES_SCHEMA",
    "SCHEMA_VERSION",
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
    "load_animation",
    "load_samples",
    "random_camera_paths",
    "save_animation",
    "save_samples",
    "wrap_distance",
]
