"""Per-curve outline data and the one step that turns a list of it into curves."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch

from ..curves.bezier import BezierSpline
from ..curves.rational import RationalBezierSpline

Tensor = torch.Tensor


@dataclass(frozen=True)
class CurveData:
    """One composite Bezier path read from a file: the data, before any curve is built.

    Attributes:
        control_points: ``(n, D)``: ``n = degree·m + 1`` for an open path of ``m``
            segments, ``n = degree·m`` for a closed one (its last segment ends at the first
            point), as [`RationalBezierSpline`][torcharc.RationalBezierSpline] takes them.
        weights: ``(n,)`` positive weights of a rational path (elliptical arcs), or ``None``
            for a polynomial one (every weight 1: lines, quadratics, cubics).
        degree: the degree of every segment (2 for lines, quadratics and arcs, 3 with
            cubics; lower-degree pieces are raised exactly).
        closed: whether the path is closed (SVG ``Z``; every font contour).
    """

    control_points: Tensor
    weights: Tensor | None
    degree: int
    closed: bool

    @property
    def num_segments(self) -> int:
        """Number of segments ``m``."""
        n = self.control_points.shape[0]
        return n // self.degree if self.closed else (n - 1) // self.degree

    def curve(self) -> BezierSpline | RationalBezierSpline:
        """This path alone: a [`BezierSpline`][torcharc.BezierSpline] when polynomial, else a
        [`RationalBezierSpline`][torcharc.RationalBezierSpline]."""
        if self.weights is None:
            return BezierSpline(self.control_points, self.degree, closed=self.closed)
        return RationalBezierSpline(self.control_points, self.weights, self.degree,
                                    closed=self.closed)


def as_batch(curves: Sequence[CurveData]) -> list[BezierSpline | RationalBezierSpline]:
    """The curves of a file, from their per-curve data: for now a list of single curves.

    Temporary: every reader returns what this function returns, so that it alone changes
    when curves of different segment counts can be held in one ragged batch (then it
    returns one batch with ``batch_shape == (B,)``). Until then each path is its own curve
    ([`CurveData.curve`][torcharc.io.CurveData.curve]), in file order.
    """
    return [c.curve() for c in curves]
