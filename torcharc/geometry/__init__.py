"""Geometry along curves: tangent, curvature, torsion, frames, closest points, rotations.

``torcharc.geometry`` is the home of these names; they are not re-exported at the top level.
"""

from .closest import ClosestPoint, closest_point
from .frames import (
    Frame,
    FrenetFrame,
    curvature,
    frenet_frame,
    look_along,
    rotation_minimizing_frame,
    torsion,
    unit_tangent,
    up_frame,
)
from .rotations import matrix_to_quaternion, quaternion_continuity, quaternion_to_matrix

__all__ = [
    "ClosestPoint",
    "Frame",
    "FrenetFrame",
    "closest_point",
    "curvature",
    "frenet_frame",
    "look_along",
    "matrix_to_quaternion",
    "quaternion_continuity",
    "quaternion_to_matrix",
    "rotation_minimizing_frame",
    "torsion",
    "unit_tangent",
    "up_frame",
]
