"""Catmull-Rom splines with uniform, centripetal or chordal knot spacing."""

from __future__ import annotations

import math
import numbers

import torch

from .._math import safe_norm
from .._validation import control_points
from .bezier import PiecewiseBezier
from .hermite import hermite_to_bezier

Tensor = torch.Tensor


def _knot_intervals(points: Tensor, alpha: float) -> Tensor:
    """Knot intervals ``|P_{j+1} - P_j|^alpha`` of a polygon, ``(*batch, L, D) -> (*batch, L-1)``.

    A chord no longer than ``eps·(longest chord of its curve)`` counts as coincident points
    and gets the interval 0 exactly (``alpha = 0`` gives 1 everywhere), with gradients kept
    finite by evaluating the power only where the chord is positive.
    """
    chords = safe_norm(torch.diff(points, dim=-2))                     # (*batch, L-1)
    if alpha == 0.0:
        return torch.ones_like(chords)
    scale = chords.detach().amax(-1, keepdim=True)
    coincident = chords.detach() <= torch.finfo(chords.dtype).eps * scale
    safe = torch.where(coincident, torch.ones_like(chords), chords)
    return torch.where(coincident, torch.zeros_like(chords), safe.pow(alpha))


def _ratio(num: Tensor, den: Tensor) -> Tensor:
    """``num / den[..., None]``, with a zero denominator read as 1 (its numerator is ~0 then)."""
    den = torch.where(den > 0, den, torch.ones_like(den))
    return num / den[..., None]


class CatmullRom(PiecewiseBezier):
    """A Catmull-Rom spline through every point, with knot spacing ``|P_{i+1} - P_i|^alpha``.

    ``alpha = 0`` is the uniform, ``0.5`` the centripetal and ``1`` the chordal spline
    (Barry-Goldman's recursive construction; Yuksel, Schaefer and Keyser, "On the
    parameterization of Catmull-Rom curves", 2009: the centripetal curve has no cusp and no
    self-intersection within a segment). Segment ``i`` runs from ``P_i`` to ``P_{i+1}``; with
    ``Δ0, Δ1, Δ2`` the knot intervals of the chords around it, its end derivatives in the local
    parameter ``u`` are:

        T1 = Δ1·[(P_i - P_{i-1})/Δ0 - (P_{i+1} - P_{i-1})/(Δ0 + Δ1)] + (P_{i+1} - P_i)
        T2 = (P_{i+1} - P_i) - Δ1·[(P_{i+2} - P_i)/(Δ1 + Δ2) - (P_{i+2} - P_{i+1})/Δ2]

    and its Bezier control points ``P_i, P_i + T1/3, P_{i+1} - T2/3, P_{i+1}``. For
    ``alpha = 0`` this is the classic ``B1 = P_i + (P_{i+1} - P_{i-1})/6``,
    ``B2 = P_{i+1} - (P_{i+2} - P_i)/6``.

    **Ends.** An open spline (``n - 1`` segments) uses the phantom points ``2·P_0 - P_1`` and
    ``2·P_{n-1} - P_{n-2}`` (three.js's ``CatmullRomCurve3``); ``n = 2`` gives the straight
    segment at constant speed. A closed spline (``n`` segments, ``P(1) = P(0)``) wraps around.

    **Continuity.** The tangent direction is continuous at every point, across the wrap of
    a closed spline included (G1). Because global ``t`` maps uniformly onto segments, ``dP/dt``
    itself is continuous (C1) for ``alpha = 0``; for ``alpha > 0`` its length jumps by the
    ratio of the two knot intervals meeting at the point (the spline is C1 in its knot
    parameter). Reparametrise by arc length for constant speed.

    **Coincident points.** A chord of length 0 (below ``eps`` times the curve's longest chord)
    gets knot interval 0 for ``alpha > 0``, and every ``x/Δ`` term with ``Δ = 0`` is taken
    as 0 (its numerator vanishes too) — the limit of the formulas as the points merge for
    ``alpha < 1``. The segment between two coincident points is then a constant point and
    the spline comes to rest there; positions, derivatives and gradients stay finite. (For
    ``alpha = 0`` every interval is 1 and duplicates need no special case.)

    Args:
        points: ``(*batch, n, D)``; ``n >= 2`` (open) or ``n >= 3`` (closed).
        alpha: knot exponent in ``[0, 1]`` (default 0.5, centripetal).
        closed: join the last point back to the first with a segment.
        learnable: store the points as an ``nn.Parameter`` (else a buffer).

    Raises:
        TypeError: non-floating points, non-real ``alpha``, non-bool ``closed``.
        ValueError: wrong ndim, too few points, NaN/Inf entries, ``alpha`` outside [0, 1].

    Shape:
        - ``points``: ``(*batch, n, D)``.
        - [`segment_control_points`][torcharc.CatmullRom.segment_control_points]:
          ``(*batch, m, 4, D)`` with ``m = n - 1`` (open) or ``m = n`` (closed).

    Example:
        >>> pts = torch.tensor([[0., 0.], [1., 1.], [2., 0.], [3., 1.]])
        >>> curve = CatmullRom(pts, alpha=0.5)
        >>> curve(torch.linspace(0, 1, 7)).shape
        torch.Size([7, 2])
    """

    RAGGED = (("points", 2),)

    def __init__(self, points, alpha: float = 0.5, closed: bool = False, *,
                 learnable: bool = False) -> None:
        points = self._one_batch("points", points)
        super().__init__(degree=3, closed=closed, points_per_segment=1)
        if isinstance(alpha, bool) or not isinstance(alpha, numbers.Real):
            raise TypeError(f"alpha must be a real number in [0, 1], got {type(alpha).__name__}")
        alpha = float(alpha)
        if not (math.isfinite(alpha) and 0.0 <= alpha <= 1.0):
            raise ValueError(
                f"alpha must lie in [0, 1] (0 uniform, 0.5 centripetal, 1 chordal), got {alpha}"
            )
        self._alpha = alpha
        minimum = 3 if self._closed else 2
        pts = control_points("points", points, min_points=minimum,
                             what="(closed spline)" if self._closed else "(one segment)")
        self._store("points", pts, learnable)

    @property
    def _reference(self) -> Tensor:
        return self.points

    @property
    def alpha(self) -> float:
        """Knot exponent: 0 uniform, 0.5 centripetal, 1 chordal."""
        return self._alpha

    _ABOUT_ORIGIN = True

    def segment_control_points(self) -> Tensor:
        """Bezier control points of every segment, shape ``(*batch, m, 4, D)``."""
        return self._segments_about(None)

    def _segments_about(self, origin: Tensor | None) -> Tensor:
        p = self.points if origin is None else self.points - origin
        if self._closed:
            ext = torch.cat([p[..., -1:, :], p, p[..., :2, :]], dim=-2)       # n + 3 points
        else:
            first = 2.0 * p[..., :1, :] - p[..., 1:2, :]
            last = 2.0 * p[..., -1:, :] - p[..., -2:-1, :]
            ext = torch.cat([first, p, last], dim=-2)                          # n + 2 points
        m = ext.shape[-2] - 3
        dt = _knot_intervals(ext, self._alpha)                                 # (*batch, m + 2)
        dt0, dt1, dt2 = dt[..., :m], dt[..., 1:m + 1], dt[..., 2:m + 2]
        p0, p1 = ext[..., :m, :], ext[..., 1:m + 1, :]
        p2, p3 = ext[..., 2:m + 2, :], ext[..., 3:m + 3, :]
        w = dt1[..., None]
        t1 = w * (_ratio(p1 - p0, dt0) - _ratio(p2 - p0, dt0 + dt1)) + (p2 - p1)
        t2 = (p2 - p1) - w * (_ratio(p3 - p1, dt1 + dt2) - _ratio(p3 - p2, dt2))
        return hermite_to_bezier(p1, t1, p2, t2)

    def extra_repr(self) -> str:
        return f"{super().extra_repr()}, alpha={self._alpha}, closed={self._closed}"
