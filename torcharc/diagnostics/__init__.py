"""Diagnostics: measure motion (apparent speeds, surges) and compare inversion methods (also
as a written report).

``torcharc.diagnostics`` is the home of these names; they are not re-exported at the top
level.
"""

from .inversions import compare_inversions
from .report import write_comparison_report
from .speeds import SpeedComparison, apparent_speed, compare_speeds, frame_speeds, surge_ratio

__all__ = ["SpeedComparison", "apparent_speed", "compare_inversions", "compare_speeds",
           "frame_speeds", "surge_ratio", "write_comparison_report"]
