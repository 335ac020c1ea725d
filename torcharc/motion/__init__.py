"""Motion along curves: speed profiles, frames, distance-keyed data, closest points, animation."""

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
