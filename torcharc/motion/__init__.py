"""Motion along curves: speed profiles, frames, distance-keyed data, closest points, animation.

Everything here is re-exported at the top level (``torcharc.animate``,
``torcharc.ConstantSpeed``, ...).
"""

from .animation import Animation, animate, frame_speeds, random_camera_paths, surge_ratio
from .closest import ClosestPoint, closest_point
from .export import (
    ANIMATION_SCHEMA,
    SAMPLES_SCHEMA,
    SCHEMA_VERSION,
    load_animation,
    load_samples,
    save_animation,
    save_samples,
)
from .frames import (
    Frame,
    FrenetFrame,
    curvature,
    frenet_frame,
    look_along,
    matrix_to_quaternion,
    quaternion_continuity,
    quaternion_to_matrix,
    rotation_minimizing_frame,
    torsion,
    unit_tangent,
    up_frame,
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
    "ClosestPoint",
    "ConstantSpeed",
    "DistanceKeyed",
    "Ease",
    "FixedDuration",
    "Frame",
    "FrenetFrame",
    "Markers",
    "PiecewiseLinearSpeed",
    "SpeedFunction",
    "SpeedProfile",
    "Timeline",
    "Trapezoid",
    "animate",
    "closest_point",
    "curvature",
    "frame_speeds",
    "frenet_frame",
    "load_animation",
    "load_samples",
    "look_along",
    "matrix_to_quaternion",
    "quaternion_continuity",
    "quaternion_to_matrix",
    "random_camera_paths",
    "rotation_minimizing_frame",
    "save_animation",
    "save_samples",
    "surge_ratio",
    "torsion",
    "unit_tangent",
    "up_frame",
    "wrap_distance",
]
