"""Composite rational Bezier paths: conics (circular and elliptical arcs) exactly."""

from __future__ import annotations

import torch

from .._validation import control_points
from .bezier import PiecewiseBezier
from .bspline import checked_weights, rational_derivatives

Tensor = torch.Tensor


class RationalBezierSpline(PiecewiseBezier):
    """A composite path of ``m`` rational Bezier segments of one degree sharing end points.

    Segment ``k`` is ``P(u) = Σ_i B_{i,d}(u) w_i C_i / Σ_i B_{i,d}(u) w_i`` over its
    ``d + 1`` control points ``C_i`` with weights ``w_i > 0``. A rational quadratic is any
    conic exactly: a circular arc of angle ``θ <= π/2`` from ``A`` to ``B`` has middle point
    ``M/cos(θ/2)`` (``M`` the mid-angle point) and weights ``(1, cos(θ/2), 1)``.

    The path is evaluated as the polynomial Bezier path of the homogeneous points
    ``(w_i C_i, w_i)`` in ``D + 1`` dimensions, then projected; derivatives up to any order
    follow exactly from the quotient rule (``P' = (X' - P w')/w``,
    ``P'' = (X'' - 2P'w' - P w'')/w``, ...), about the first control point (the quotient
    rule cancels to the coordinates' size: so it is the curve's own, and a curve far from
    the origin keeps its accuracy). Global ``t`` maps uniformly onto segments as
    for [`BezierSpline`][torcharc.BezierSpline]: segment ``k`` covers ``[b_k, b_{k+1}]``
    with ``b_k = k/m`` (the [`PiecewiseBezier`][torcharc.PiecewiseBezier] base owns
    ``degree``, ``closed``, ``num_segments`` and these
    [`breakpoints`][torcharc.PiecewiseBezier.breakpoints]); its segments are rational, so
    evaluation goes through their homogeneous points, not the polynomial path of
    ``segment_control_points``.

    A closed path (``closed=True``) has ``n = degree·m`` control points: its last segment
    ends at the first point (and weight), so ``P(1) == P(0)`` and distances may wrap.

    Args:
        control_points: ``(*batch, n, D)`` with ``n = degree·m + 1`` (open) or
            ``n = degree·m`` (closed), ``m >= 1``; segment ``k`` uses points
            ``degree·k .. degree·(k+1)`` (modulo ``n`` when closed).
        weights: ``(*batch, n)`` finite weights ``> 0``, one per control point (a point
            shared by two segments has one weight; scaling one segment's weights by a
            constant does not change its shape, so this loses no generality).
        degree: degree of every segment (default 3).
        closed: the last segment ends at the first control point.
        learnable: store control points and weights as ``nn.Parameter`` (else buffers).
            Learned weights are not kept positive by the module.

    Raises:
        TypeError: non-floating control points or weights, non-int ``degree``, non-bool
            ``closed``.
        ValueError: a point count that does not fit ``degree`` and ``closed``, NaN/Inf
            entries, weights of the wrong shape or not ``> 0``.

    Shape:
        - ``control_points``: ``(*batch, n, D)``; ``weights``: ``(*batch, n)``.
        - [`segment_control_points`][torcharc.RationalBezierSpline.segment_control_points]:
          ``(*batch, m, degree + 1, D)``;
          [`segment_weights`][torcharc.RationalBezierSpline.segment_weights]:
          ``(*batch, m, degree + 1)``.

    Example:
        >>> import math
        >>> c = math.sqrt(0.5)
        >>> quarter = RationalBezierSpline(torch.tensor([[1., 0.], [1., 1.], [0., 1.]]),
        ...                                torch.tensor([1., c, 1.]), degree=2)
        >>> bool(torch.allclose(quarter(torch.linspace(0, 1, 9)).norm(dim=-1), torch.ones(9)))
        True
    """

    RAGGED = (("control_points", 2), ("weights", 1))

    def __init__(self, control_points, weights, degree: int = 3, *, closed: bool = False,
                 learnable: bool = False) -> None:
        control_points = self._one_batch("control_points", control_points)
        super().__init__(degree=degree, closed=closed)
        pts = _checked_points(control_points, self._degree, self._closed)
        w = checked_weights(weights, pts)
        self._store("control_points", pts, learnable)
        self._store("weights", w, learnable)

    def _segments(self, value: Tensor) -> Tensor:
        """Overlapping windows ``(*batch, n, E) -> (*batch, m, degree + 1, E)``."""
        d = self._degree
        if self._closed:
            value = torch.cat([value, value[..., :1, :]], dim=-2)
        return value.unfold(-2, d + 1, d).transpose(-1, -2)

    def segment_control_points(self) -> Tensor:
        """Control points of every segment, shape ``(*batch, m, degree + 1, D)``."""
        return self._segments(self.control_points)

    def segment_weights(self) -> Tensor:
        """Weights of every segment, shape ``(*batch, m, degree + 1)``."""
        return self._segments(self.weights[..., None])[..., 0]

    def homogeneous_segments(self) -> Tensor:
        """Homogeneous points ``(w·C, w)`` of every segment, ``(*batch, m, degree + 1, D + 1)``.

        The polynomial Bezier path of these points projects (divide by the last coordinate)
        onto the curve.
        """
        return self._homogeneous_about(None)

    def _homogeneous_about(self, origin: Tensor | None) -> Tensor:
        """`homogeneous_segments` of the control points less ``origin`` (``None``: as they
        are)."""
        pts = self.control_points if origin is None else self.control_points - origin
        w = self.weights[..., None]
        return self._segments(torch.cat([pts * w, w], dim=-1))

    def _derivatives(self, t: Tensor, order: int) -> list[Tensor]:
        # Homogeneous about the first control point: see `rational_derivatives`.
        origin = self.control_points[..., :1, :]
        segments = self._homogeneous_about(origin)
        homogeneous = [self._segment_derivative(segments, t, k) for k in range(order + 1)]
        return rational_derivatives(homogeneous, order, origin)

    def _derivative(self, t: Tensor, k: int) -> Tensor:
        return self._derivatives(t, k)[k]       # the quotient rule needs the lower orders

    def _velocity_polynomial(self, lo: Tensor, hi: Tensor) -> Tensor | None:
        return None                             # not a polynomial: the nodes one by one

    def extra_repr(self) -> str:
        return (f"{super().extra_repr()}, degree={self._degree}, m={self.num_segments}, "
                f"closed={self._closed}")


def _checked_points(value, degree: int, closed: bool) -> Tensor:
    if closed:
        minimum, what = max(2, degree), f"(a closed degree-{degree} path, n = degree·m)"
    else:
        minimum, what = degree + 1, f"(one degree-{degree} segment)"
    pts = control_points("control_points", value, min_points=minimum, what=what)
    n = pts.shape[-2]
    if closed and n % degree:
        raise ValueError(
            f"control_points of a closed degree-{degree} RationalBezierSpline must number "
            f"degree·m (e.g. {degree}, {2 * degree}, ...), got n = {n}"
        )
    if not closed and (n - 1) % degree:
        raise ValueError(
            f"control_points of an open degree-{degree} RationalBezierSpline must number "
            f"degree·m + 1 (e.g. {degree + 1}, {2 * degree + 1}, ...), got n = {n}"
        )
    return pts
