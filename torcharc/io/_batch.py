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


def _raised(c: CurveData, degree: int, rational: bool) -> tuple[Tensor, Tensor | None]:
    """``c``'s control points (and weights when ``rational``) raised exactly to ``degree``."""
    w = c.weights if c.weights is not None else torch.ones_like(c.control_points[:, 0])
    if c.degree == degree:
        return c.control_points, (w if rational else None)
    hom = torch.cat([c.control_points * w[:, None], w[:, None]], -1).double()
    if c.closed:
        hom = torch.cat([hom, hom[:1]])
    pieces = hom.unfold(0, c.degree + 1, c.degree).transpose(-1, -2)    # (m, d+1, D+1)
    for k in range(c.degree, degree):                                    # one degree a step
        i = torch.arange(1, k + 1, dtype=hom.dtype, device=hom.device)[:, None] / (k + 1)
        inner = i * pieces[:, :-1] + (1 - i) * pieces[:, 1:]
        pieces = torch.cat([pieces[:, :1], inner, pieces[:, -1:]], 1)
    rows = torch.cat([pieces[:, :-1].reshape(-1, hom.shape[-1]), pieces[-1:, -1]])
    if c.closed:
        rows = rows[:-1]
    rows = rows.to(c.control_points.dtype)
    weights = rows[:, -1]
    return rows[:, :-1] / weights[:, None], (weights if rational else None)


def as_batch(curves: Sequence[CurveData]):
    """One ragged batch of all the paths of a file (``batch_shape == (B,)``, file order).

    Paths of lower degree are raised exactly to the highest, and when any path is rational
    (an elliptical arc) all are held as rational paths (weight 1 where polynomial); each
    path keeps its own ``closed``. Returns a
    [`BezierSpline`][torcharc.BezierSpline] batch, or a
    [`RationalBezierSpline`][torcharc.RationalBezierSpline] one, or ``None`` when there
    is no path.
    """
    if not curves:
        return None
    degree = max(c.degree for c in curves)
    rational = any(c.weights is not None for c in curves)
    raised = [_raised(c, degree, rational) for c in curves]
    points = [p for p, _ in raised]
    flags = [c.closed for c in curves]
    closed = flags[0] if len(set(flags)) == 1 else flags
    if rational:
        return RationalBezierSpline.ragged(points, [w for _, w in raised], degree, closed=closed)
    return BezierSpline.ragged(points, degree, closed=closed)
