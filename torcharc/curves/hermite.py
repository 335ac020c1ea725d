"""Cubic Hermite splines: a path through given points with given tangents."""

from __future__ import annotations

import torch

from .._validation import as_float_tensor, check_device, control_points
from .bezier import PiecewiseBezier

Tensor = torch.Tensor


def hermite_to_bezier(p0: Tensor, t0: Tensor, p1: Tensor, t1: Tensor) -> Tensor:
    """Cubic Bezier controls ``(P0, P0 + T0/3, P1 - T1/3, P1)`` stacked on dim ``-2``.

    The tangents are derivatives with respect to the segment's own parameter ``u`` in [0, 1].

    Shape:
        - each input: ``(..., D)``.
        - returns: ``(..., 4, D)``.
    """
    return torch.stack([p0, p0 + t0 / 3.0, p1 - t1 / 3.0, p1], dim=-2)


class Hermite(PiecewiseBezier):
    """A cubic Hermite spline: ``m = n - 1`` cubic segments through ``n`` points.

    Segment ``k`` runs from ``P_k`` to ``P_{k+1}`` with end derivatives ``T_k`` and
    ``T_{k+1}`` taken with respect to the **local** segment parameter ``u`` in [0, 1] (the
    usual Hermite convention): its Bezier control points are
    ``P_k, P_k + T_k/3, P_{k+1} - T_{k+1}/3, P_{k+1}``. The global ``t`` maps uniformly onto
    the segments (``u = t·m - k``), so at the knot ``t = k/m``:

        P(k/m) = P_k,    dP/dt(k/m) = m·T_k.

    Both one-sided derivatives at an interior knot equal ``m·T_k``: the path is C1. A
    ``closed`` spline has ``m = n`` segments, the last from ``P_{n-1}`` back to ``P_0``.

    Args:
        points: ``(*batch, n, D)`` with ``n >= 2``, the points passed through.
        tangents: ``(*batch, n, D)``, same shape, ``dP/du`` at each point.
        closed: the spline is a loop (``P(1) = P(0)``; distances may wrap).
        learnable: store points and tangents as ``nn.Parameter`` (else buffers).

    Raises:
        TypeError: non-floating points or tangents, a non-bool ``closed``.
        ValueError: wrong ndim, fewer than 2 points, NaN/Inf entries, tangents whose shape
            differs from the points', or tangents on another device.

    Shape:
        - ``points``, ``tangents``: ``(*batch, n, D)``.
        - [`segment_control_points`][torcharc.Hermite.segment_control_points]:
          ``(*batch, m, 4, D)``.

    Example:
        >>> pts = torch.tensor([[0., 0.], [1., 1.], [2., 0.]])
        >>> curve = Hermite(pts, torch.tensor([[1., 0.], [1., 0.], [1., 0.]]))
        >>> curve(torch.tensor([0.5])).tolist()
        [[1.0, 1.0]]
    """

    RAGGED = (("points", 2), ("tangents", 2))

    def __init__(self, points, tangents, *, closed: bool = False,
                 learnable: bool = False) -> None:
        points = self._one_batch("points", points)
        super().__init__(degree=3, closed=closed, points_per_segment=1)
        pts = control_points("points", points, min_points=2, what="(one segment)")
        tan = as_float_tensor("tangents", tangents)
        check_device("tangents", tan, pts.device)
        tan = control_points("tangents", tan, min_points=1)
        if tan.shape != pts.shape:
            raise ValueError(
                f"tangents must have the same shape as points (one tangent per point), got "
                f"points of shape {tuple(pts.shape)} and tangents of shape {tuple(tan.shape)}"
            )
        dtype = torch.promote_types(pts.dtype, tan.dtype)
        self._store("points", pts.to(dtype), learnable)
        self._store("tangents", tan.to(dtype), learnable)

    @property
    def _reference(self) -> Tensor:
        return self.points

    _ABOUT_ORIGIN = True

    def segment_control_points(self) -> Tensor:
        """Bezier control points of every segment, shape ``(*batch, m, 4, D)``."""
        return self._segments_about(None)

    def _segments_about(self, origin: Tensor | None) -> Tensor:
        p, v = self.points, self.tangents
        if origin is not None:
            p = p - origin
        if self._closed:
            p = torch.cat([p, p[..., :1, :]], dim=-2)
            v = torch.cat([v, v[..., :1, :]], dim=-2)
        return hermite_to_bezier(p[..., :-1, :], v[..., :-1, :], p[..., 1:, :], v[..., 1:, :])
