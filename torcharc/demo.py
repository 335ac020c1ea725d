"""The built-in demo (``torcharc demo``): a spline whose constant-``t`` motion lurches, and
the figures that show it, measured once so that the printed text and the pictures agree."""

from __future__ import annotations

from typing import NamedTuple

import torch

from .curves.catmull_rom import CatmullRom
from .diagnostics.speeds import SpeedComparison, compare_speeds
from .entry import arc_length
from .reparam import sample_constant_speed

Tensor = torch.Tensor

__all__ = ["DEMO_WAYPOINTS", "DemoReport", "demo_curve", "demo_report"]

# The demo's waypoints: two close together on the left, one far to the right. With uniform
# parameter spacing each of the two segments gets half of t although the first is short.
DEMO_WAYPOINTS: tuple[tuple[float, float], ...] = ((0.0, 0.0), (0.5, 0.2), (10.0, 0.0))


def demo_curve() -> CatmullRom:
    """The uniform (``alpha = 0``) Catmull-Rom spline through ``DEMO_WAYPOINTS``, float64."""
    return CatmullRom(torch.tensor(DEMO_WAYPOINTS, dtype=torch.float64), alpha=0.0)


class DemoReport(NamedTuple):
    """The demo's figures, for ``m`` segments and ``F`` frames.

    Attributes:
        curve: the demo's spline.
        ends: ``(m + 1, 2)`` the segments' end points.
        chords: ``(m,)`` straight-line distance of each segment.
        lengths: ``(m,)`` arc length of each segment.
        t_share: ``(m,)`` each segment's share of the parameter ``t``.
        s_share: ``(m,)`` each segment's share of the length.
        frames_at_t: frames of an ``F``-frame animation on each segment when ``t`` steps
            evenly (a frame on a joint counts for the later segment).
        frames_at_speed: the same at constant speed.
        speeds: the apparent speeds over the ``F`` frames, both ways
            ([`compare_speeds`][torcharc.diagnostics.compare_speeds]): the one source of
            the surge ratios, which ``speed.png`` draws too.
    """

    curve: CatmullRom
    ends: Tensor
    chords: Tensor
    lengths: Tensor
    t_share: Tensor
    s_share: Tensor
    frames_at_t: list[int]
    frames_at_speed: list[int]
    speeds: SpeedComparison

    @property
    def total(self) -> float:
        """The curve's length ``L``."""
        return float(self.lengths.sum())

    @property
    def num_frames(self) -> int:
        """``F``."""
        return self.speeds.tau.shape[-1]

    @property
    def speed_range(self) -> tuple[float, float]:
        """Lowest and highest apparent speed between frames at constant ``t``."""
        return float(self.speeds.constant_t.min()), float(self.speeds.constant_t.max())

    @property
    def surge(self) -> float:
        """Max/min apparent speed at constant ``t`` over the frames."""
        return float(self.speeds.surge_constant_t)

    @property
    def surge_constant_speed(self) -> float:
        """Max/min apparent speed at constant speed over the frames (1 up to the method's
        error)."""
        return float(self.speeds.surge_constant_speed)


def demo_report(frames: int = 100, *, method="table", **options) -> DemoReport:
    """The demo's figures for an animation of ``frames`` frames.

    Args:
        frames: frames of the animation, ``>= 2``.
        method, **options: the inversion of the constant-speed motion.

    Returns:
        the [`DemoReport`][torcharc.demo.DemoReport].
    """
    curve = demo_curve()
    knots = curve.breakpoints                                    # (m + 1,)
    ends = curve(knots)                                          # (m + 1, 2)
    lengths = arc_length(curve, knots).diff(dim=-1)              # (m,)
    counts = [torch.bincount(torch.bucketize(x, knots[1:-1], right=True),
                             minlength=len(lengths)).tolist()
              for x in (torch.linspace(0.0, 1.0, frames, dtype=torch.float64),
                        sample_constant_speed(curve, frames, method=method, **options).t)]
    return DemoReport(
        curve=curve, ends=ends, chords=torch.linalg.vector_norm(ends.diff(dim=-2), dim=-1),
        lengths=lengths, t_share=knots.diff(dim=-1), s_share=lengths / lengths.sum(),
        frames_at_t=counts[0], frames_at_speed=counts[1],
        speeds=compare_speeds(curve, frames, method=method, **options))
