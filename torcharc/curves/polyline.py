"""Polylines: straight segments between consecutive points."""

from __future__ import annotations

import torch

from .._validation import control_points
from .bezier import PiecewiseBezier

Tensor = torch.Tensor


class Polyline(PiecewiseBezier):
    """A piecewise-linear path through ``n`` points: degree-1 Bezier segments.

    Segment ``k`` is ``P(t) = (1 - u)·P_k + u·P_{k+1}`` with ``u = t·m - k``: global ``t``
    maps uniformly onto the ``m`` segments whatever their lengths, so the velocity
    ``m·(P_{k+1} - P_k)`` jumps at every joint, and
    [`breakpoints`][torcharc.Curve.breakpoints] sit at the joints ``k/m`` (arc-length code
    never integrates across them). A closed polyline adds the segment from the last point back to
    the first (``m = n``).

    Args:
        points: ``(*batch, n, D)`` with ``n >= 2``.
        closed: join the last point back to the first.
        learnable: store the points as an ``nn.Parameter`` (else a buffer).

    Raises:
        TypeError: non-floating points, non-bool ``closed``.
        ValueError: wrong ndim, fewer than 2 points, NaN/Inf entries.

    Shape:
        - ``points``: ``(*batch, n, D)``.
        - [`segment_control_points`][torcharc.Polyline.segment_control_points]:
          ``(*batch, m, 2, D)`` with ``m = n - 1`` (open) or ``m = n`` (closed).

    Example:
        >>> curve = Polyline(torch.tensor([[0., 0.], [1., 0.], [1., 2.]]))
        >>> curve(torch.tensor([0.25, 0.75])).tolist()
        [[0.5, 0.0], [1.0, 1.0]]
    """

    RAGGED = (("points", 2),)

    def __init__(self, points, closed: bool = False, *, learnable: bool = False) -> None:
        points = self._one_batch("points", points)
        super().__init__(degree=1, closed=closed, points_per_segment=1)
        pts = control_points("points", points, min_points=2, what="(one segment)")
        self._store("points", pts, learnable)

    @property
    def _reference(self) -> Tensor:
        return self.points

    def segment_control_points(self) -> Tensor:
        """End points of every segment, shape ``(*batch, m, 2, D)``."""
        p = self.points
        ends = torch.cat([p[..., 1:, :], p[..., :1, :]], dim=-2) if self._closed else p[..., 1:, :]
        starts = p if self._closed else p[..., :-1, :]
        return torch.stack([starts, ends], dim=-2)

    def extra_repr(self) -> str:
        return f"{super().extra_repr()}, closed={self._closed}"
