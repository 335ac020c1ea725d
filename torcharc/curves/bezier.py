"""Bezier curves: one segment of any degree, and composite (piecewise) Bezier paths.

Every piecewise-polynomial family of torcharc (Bezier paths, Hermite, Catmull-Rom,
polylines) converts its data to Bezier control points per segment and is evaluated here.
"""

from __future__ import annotations

import abc
from collections.abc import Callable

import torch

from .._math import (
    POWER_BASIS_MAX_DEGREE,
    bezier_basis,
    cached,
    falling_factorial,
    forward_differences,
    horner,
    power_coefficients,
)
from .._precision import guarded
from .._validation import broadcast_shapes, check_bool, check_positive_int, control_points
from .base import ControlPointCurve, fitted_max_degree, fitted_velocity_polynomial
from .measuring import once

Tensor = torch.Tensor


def _bezier_derivative(ctrl: Tensor, u: Tensor, k: int) -> Tensor:
    """k-th derivative of Bezier curves with control points ``ctrl`` ``(*cb, d+1, D)`` at ``u``.

    ``u`` is ``(N,)`` or ``(*batch, N)``. The k-th derivative of a degree-d Bezier is the
    degree-(d-k) Bezier of the k-th forward differences, times ``d!/(d-k)!``.
    """
    degree = ctrl.shape[-2] - 1
    if k > degree:
        shape = broadcast_shapes(ctrl.shape[:-2], u.shape[:-1])
        return ctrl.new_zeros(*shape, u.shape[-1], ctrl.shape[-1])
    diffs = forward_differences(ctrl, k)
    c = falling_factorial(degree, k)
    if u.ndim > 1 and degree - k <= POWER_BASIS_MAX_DEGREE:
        # Per-curve parameters: Horner in the power basis, coordinate by coordinate, with
        # the derivative's constant folded into the few coefficients.
        coef = power_coefficients(diffs)
        return horner(coef * c if c != 1.0 else coef, u)
    # Shared parameters: one (N, r) basis times every curve's coefficients is a matmul.
    basis, coef = bezier_basis(u, diffs)                               # (..., N, d+1-k)
    val = torch.matmul(basis, coef)                                    # (..., N, D)
    return val * c if c != 1.0 else val


class Bezier(ControlPointCurve):
    """A single Bezier curve of any degree, ``P(t) = Σ_i B_{i,n-1}(t) C_i``.

    Derivatives are the Bezier curves of the control points' forward differences, exact to
    rounding. A curve (or derivative) of degree at most 3 is converted to the power basis
    and evaluated by Horner's rule or one matrix product with ``[1, u, u², u³]`` (on
    ``[0, 1]`` the conversion loses at most a few units in the last place); higher degrees
    use the Bernstein basis built by the de Casteljau recursion (convex combinations only,
    hence stable at any degree).

    Args:
        control_points: ``(*batch, n, D)`` with ``n >= 2`` (degree ``n - 1``).
        learnable: store the control points as an ``nn.Parameter`` (else a buffer).

    Raises:
        TypeError: non-floating control points.
        ValueError: wrong ndim, fewer than 2 points, NaN/Inf entries.

    Example:
        >>> curve = Bezier(torch.tensor([[0., 0.], [1., 2.], [3., 0.]]))
        >>> curve(torch.linspace(0, 1, 5)).shape
        torch.Size([5, 2])
    """

    def __init__(self, control_points, *, learnable: bool = False) -> None:
        super().__init__()
        pts = _checked(control_points, min_points=2, what="(degree >= 1)")
        self._store("control_points", pts, learnable)

    @property
    def degree(self) -> int:
        return self.control_points.shape[-2] - 1

    def _derivatives(self, t: Tensor, order: int) -> list[Tensor]:
        return [_bezier_derivative(self.control_points, t, k) for k in range(order + 1)]

    def _derivative(self, t: Tensor, k: int) -> Tensor:
        return _bezier_derivative(self.control_points, t, k)

    def _velocity_polynomial(self, lo: Tensor, hi: Tensor) -> Tensor | None:
        if guarded(self):
            return None
        return _velocity_polynomial(self.control_points.unsqueeze(-3), lo, hi,
                                    lambda: once(self, "velocity", lambda: velocity_coefficients(
                                        self.control_points.unsqueeze(-3))))

    def _search_polynomial(self, lo: Tensor, hi: Tensor) -> Tensor | None:
        # Above degree 4 the velocity has no power form of its own (its conversion loses
        # digits the tables' samples need): the slow-point search takes a fit on every
        # interval instead, good to ~1e-12 of the velocity at degree 8 in float64 (where a
        # search on the curve itself evaluates every Newton step through the Bernstein basis).
        exact = self._velocity_polynomial(lo, hi)
        if exact is not None or guarded(self) or lo.dtype != self.dtype:
            return exact
        if self.degree > fitted_max_degree(self.dtype):
            return None
        return fitted_velocity_polynomial(self, lo, hi, self.degree)


def velocity_coefficients(segments: Tensor) -> Tensor:
    """Power-form coefficients ``(*cb, m, r, D)`` of the velocity ``dP/dt`` of every one of
    the uniform ``segments`` ``(*cb, m, d + 1, D)``, in the segment's own parameter."""
    m, degree = segments.shape[-3], segments.shape[-2] - 1
    return power_coefficients(forward_differences(segments, 1)) * float(degree * m)


def _velocity_polynomial(segments: Tensor, lo: Tensor, hi: Tensor,
                         coefficients: Callable[[], Tensor] | None = None) -> Tensor | None:
    """Power-form coefficients ``(D, *batch, I, r)`` of the velocity ``dP/dt`` on intervals
    ``[lo, hi]`` ``(*batch, I)`` that each lie on one of the uniform ``segments``, in the
    interval's own parameter ``y`` (``t = lo + (hi - lo)·y``): a Taylor shift of the
    segment's power coefficients (`velocity_coefficients`, or ``coefficients()`` where the
    caller keeps them). ``None`` where the power basis does not apply (velocity of degree
    above 3) or the shapes do not fit.

    With it every interval's speed samples are one matrix product with the shared powers of
    the nodes (`Curve._interval_velocity`); a gather and a Horner step per node (and a
    scatter per node backwards) cost several times more."""
    m, degree = segments.shape[-3], segments.shape[-2] - 1
    batch = lo.shape[:-1]
    if (degree < 1 or degree - 1 > POWER_BASIS_MAX_DEGREE or lo.dtype != segments.dtype
            or broadcast_shapes(segments.shape[:-3], batch) != batch):
        return None
    coef = velocity_coefficients(segments) if coefficients is None else coefficients()
    if m == 1:
        # One segment: its coefficients broadcast over the intervals (no gather).
        a, end = lo, hi
        picked = coef.expand(*batch, *coef.shape[-3:]).movedim(-1, 0)   # (D, *batch, 1, r)
    else:
        index, a = locate_segments(lo, m)                         # a: lo's local parameter
        end = interval_end(hi, index, m)
        # Coordinates first: each coordinate's rows are then contiguous, which the speed's
        # per-coordinate passes (and their gradients) stream through.
        picked = _gather_planes(coef, index)                      # (D, *batch, I, r)
    return taylor_shift(picked, a, end)


def interval_end(hi: Tensor, index: Tensor, m: int | Tensor) -> Tensor:
    """An interval's end ``hi`` in the local parameter of segment ``index`` of ``m`` (the
    segment of its start; kept on ``[0, 1]``, as a node's)."""
    end = (hi - index.to(hi.dtype) / m) * m
    return end + (end.detach().clamp(0.0, 1.0) - end.detach())


def taylor_shift(picked: Tensor, a: Tensor, end: Tensor) -> Tensor:
    """Segment polynomials ``picked`` ``(D, *batch, I, r)`` (power form in the segment's
    parameter) rewritten in each interval's own ``y``, the interval running from local
    ``a`` to ``end`` ``(*batch, I)``: ``p(a + (end - a)·y)``."""
    q = list(picked.unbind(-1))
    # p(a + x) by repeated synthetic division, then x = w·y.
    w = end - a
    r = len(q)
    for k in range(r - 1):
        for j in range(r - 2, k - 1, -1):
            q[j] = torch.addcmul(q[j], q[j + 1], a)
    scale = torch.ones_like(w)
    for k in range(1, r):
        scale = scale * w
        q[k] = q[k] * scale
    q = torch.broadcast_tensors(*q, a.expand(picked.shape[0], *a.shape))[:r]
    return torch.stack(q, -1)


def _checked(value, *, min_points: int, what: str) -> Tensor:
    return control_points("control_points", value, min_points=min_points, what=what)


class PiecewiseBezier(ControlPointCurve):
    """Base of composite paths made of ``m`` Bezier segments of one degree.

    The global parameter maps uniformly onto segments (three.js's convention): segment
    ``k`` covers ``[b_k, b_{k+1}]`` with ``b_k = k/m`` (correctly rounded, the
    [`breakpoints`][torcharc.PiecewiseBezier.breakpoints]) and local parameter
    ``u = (t - b_k)·m``; a joint ``t = b_k`` belongs to the segment on its right whatever the
    rounding of ``b_k·m``, and ``t = 1`` to the last segment. Subclasses implement
    [`segment_control_points`][torcharc.PiecewiseBezier.segment_control_points].
    """

    def __init__(self, *, degree: int, closed: bool, points_per_segment: int | None = None
                 ) -> None:
        super().__init__()
        self._degree = check_positive_int("degree", degree)
        self._closed = check_bool("closed", closed)
        # Control rows each segment adds: ``degree`` for shared-end Bezier data, 1 for one
        # row per joint (polylines, Hermite and Catmull-Rom points).
        self._stride = self._degree if points_per_segment is None else points_per_segment

    @abc.abstractmethod
    def segment_control_points(self) -> Tensor:
        """Bezier control points of every segment, shape ``(*batch, m, degree + 1, D)``."""

    @property
    def degree(self) -> int:
        """Degree of every segment."""
        return self._degree

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def num_segments(self) -> int:
        """Number of segments ``m``: ``n/stride`` (closed) or ``(n - 1)/stride`` (open) of the
        ``n`` control rows."""
        n = self._reference.shape[-2]
        return (n if self._closed else n - 1) // self._stride

    @property
    def breakpoints(self) -> Tensor:
        """The joints ``b_k = k/m``, ``k = 0 .. m``, each the correctly rounded quotient."""
        m = self.num_segments
        return torch.arange(m + 1, dtype=self.dtype, device=self.device) / m

    #: Whether the family makes its segments' Bezier points by arithmetic on its data
    #: (Hermite's ``p + m/3``, Catmull-Rom's): they then round to the coordinates' size, and
    #: the evaluator makes them about the first data point instead (`_origin`), so that
    #: derivatives, their differences, keep the curve's own accuracy far from the world's
    #: origin (float32 Hermite at 1e4: 3e-5 of the length, not 1e-7).
    _ABOUT_ORIGIN = False

    def _origin(self) -> Tensor | None:
        """The first data row ``(*batch, 1, D)`` for families `_ABOUT_ORIGIN`, else None."""
        return self._reference[..., :1, :] if self._ABOUT_ORIGIN else None

    def _segments_about(self, origin: Tensor | None) -> Tensor:
        """`segment_control_points` less ``origin`` (``None``: as they are), made from
        data less ``origin`` by families `_ABOUT_ORIGIN`."""
        return self.segment_control_points()

    def _segments(self) -> Tensor:
        """The segments the evaluator uses (about `_origin`), made once while a call
        measures the curve (see `measuring`)."""
        return once(self, "segments", lambda: self._segments_about(self._origin()))

    def _derivatives(self, t: Tensor, order: int) -> list[Tensor]:
        segments = self._segments()                       # (*cb, m, d+1, D)
        out = [self._segment_derivative(segments, t, k) for k in range(order + 1)]
        origin = self._origin()
        if origin is not None:
            out[0] = out[0] + origin
        return out

    def _derivative(self, t: Tensor, k: int) -> Tensor:
        value = self._segment_derivative(self._segments(), t, k)
        origin = self._origin() if k == 0 else None
        return value if origin is None else value + origin

    def _velocity_polynomial(self, lo: Tensor, hi: Tensor) -> Tensor | None:
        if guarded(self):
            return None
        segments = self._segments()
        return _velocity_polynomial(segments, lo, hi, lambda: once(
            self, "velocity", lambda: velocity_coefficients(segments)))

    def _row_velocity_polynomial(self, lo: Tensor, hi: Tensor, rows: Tensor) -> Tensor | None:
        # (A subclass whose velocity is not this polynomial, a rational one, has no rows.)
        if type(self)._velocity_polynomial is not PiecewiseBezier._velocity_polynomial:
            return None
        segments = self._segments()
        m, degree = segments.shape[-3], segments.shape[-2] - 1
        if (guarded(self) or degree < 1 or degree - 1 > POWER_BASIS_MAX_DEGREE
                or lo.dtype != segments.dtype):
            return None
        coef = once(self, "velocity", lambda: velocity_coefficients(segments))
        batch = self.batch_shape
        r = coef.shape[-2]
        index, a = locate_segments(lo, m)
        end = interval_end(hi, index, m)
        picked = plane_rows(_planes(coef, batch), rows * m + index, r)   # (D, R, r)
        return taylor_shift(picked, a, end)

    @staticmethod
    def _segment_derivative(segments: Tensor, t: Tensor, k: int) -> Tensor:
        return segment_derivative(segments, t, k)


def segment_derivative(segments: Tensor, t: Tensor, k: int,
                       counts: Tensor | None = None) -> Tensor:
    """The ``k``-th derivative at ``t`` of the uniform ``segments`` ``(*cb, m, d+1, D)``;
    ``counts``: per-curve segment counts ``(*cb, 1)`` as floats where the curves have
    different numbers of segments (the rest of their rows unused, see
    `torcharc.curves.segment_rows.SegmentRows`)."""
    m, degree = segments.shape[-3], segments.shape[-2] - 1
    if counts is not None:
        m = counts
        if t.ndim == 1:
            t = t.expand(*counts.shape[:-1], t.shape[-1])
    index, u = locate_segments(t, m)
    if k > degree:
        shape = broadcast_shapes(segments.shape[:-3], t.shape[:-1])
        return segments.new_zeros(*shape, t.shape[-1], segments.shape[-1])
    # The derivative's constant: a number, or per curve (n, 1) with per-curve counts; none
    # where it is 1 (positions), whose products would only round.
    if counts is None:
        c = falling_factorial(degree, k) * float(m) ** k
        c = None if c == 1.0 else c
    else:
        c = falling_factorial(degree, k) * m ** k if k else None
    return pieces_at(forward_differences(segments, k), index, u, c)


def pieces_at(pieces: Tensor, index: Tensor, u: Tensor,
              c: float | Tensor | None = None) -> Tensor:
    """Bezier ``pieces`` ``(*cb, m, r, D)`` (a curve's segments, or their forward
    differences) at per-query ``(index, u)`` ``(N,)`` or ``(*batch, N)``, times ``c``: a
    number, per-curve factors ``(*cb, 1)``, or ``None`` (no product, which would only
    round). Returns ``(*batch, N, D)``."""
    per_curve = isinstance(c, Tensor)
    if index.ndim > 1 and pieces.shape[-2] - 1 <= POWER_BASIS_MAX_DEGREE:
        coef = power_coefficients(pieces)
        if c is not None:
            coef = coef * (c.unsqueeze(-1).unsqueeze(-1) if per_curve else c)
        return _horner_per_query(coef, index, u)
    # Difference the segments' control points first, then gather each query's segment:
    # (*batch, N, d+1-k, D).
    basis, coef = bezier_basis(u, pieces)
    gathered = _gather_segments(coef, index)
    # An explicit sum over the few control points beats a reduction over a tiny axis.
    val = basis[..., 0:1] * gathered[..., 0, :]
    for i in range(1, pieces.shape[-2]):
        val = val + basis[..., i:i + 1] * gathered[..., i, :]
    if c is None:
        return val
    return val * (c.unsqueeze(-1) if per_curve else c)


def locate_segments(t: Tensor, m: int | Tensor) -> tuple[Tensor, Tensor]:
    """Segment index and local parameter of ``t`` on ``m`` uniform segments (an int, or
    per-curve counts as floats broadcasting against ``t``, e.g. ``(*batch, 1)``).

    Segment ``k`` holds ``b_k <= t < b_{k+1}`` with ``b_k = k/m`` correctly rounded (the
    breakpoints), ``t = 1`` the last one. ``floor(t·m)`` alone is off by one where ``t·m``
    rounds across an integer (``fl(12/47)·47 = 11.999999999999998``), so it is corrected by
    comparing ``t`` with the joints themselves. The local parameter is
    ``u = (t - b_k)·m``: the difference is exact, so a joint gives ``u = 0`` exactly and
    ``u`` carries one rounding (``t·m - k`` would carry an error of ``k`` units in the last
    place); it is kept on ``[0, 1]`` (``du/dt = m`` for autograd).

    Shape: ``t`` any shape; returns ``index`` (int64) and ``u``, both of that shape.
    """
    td = t.detach()
    if isinstance(m, Tensor) or t.numel() > _SEARCHED:
        if isinstance(m, Tensor):
            seg = torch.minimum((td * m).floor_().clamp_(min=0), m - 1)
        else:
            seg = (td * m).floor_().clamp_(0, m - 1)
        # k/m as a correctly rounded division: the very values of `breakpoints`.
        up = (td >= (seg + 1) / m) & (seg < m - 1)
        down = td < seg / m
        seg = seg + up.to(seg.dtype) - down.to(seg.dtype)
        u = (t - seg / m) * m
        index = seg.long()
    else:
        # A few queries with one count for the batch: a search among the joints
        # themselves, the same segment and u (b_k is k/m either way) in a third of the
        # operations, which is what a small call pays for.
        joints = _joints(m, t.dtype, t.device, torch.is_grad_enabled())
        index = torch.searchsorted(joints, td.contiguous(), right=True).sub_(1).clamp_(0, m - 1)
        u = (t - joints[index]) * m
    shift = u.detach().clamp(0.0, 1.0) - u.detach()
    return index, u + shift


# Up to this many queries `locate_segments` searches the joints: half the time of the
# rounding-corrected floor at 2,000 queries, twice it from 16,000 (one CPU thread).
_SEARCHED = 4096


@cached(maxsize=64)
def _joints(m: int, dtype: torch.dtype, device: torch.device, grad: bool) -> Tensor:
    # The breakpoints k/m, made once per count, dtype and device (`grad` in the key: one
    # made under inference_mode is an inference tensor, see `_math._power_matrix`).
    return torch.arange(m + 1, dtype=dtype, device=device) / m


def _horner_per_query(coef: Tensor, index: Tensor, u: Tensor) -> Tensor:
    """Power-basis segments ``coef`` ``(*cb, m, r, D)`` at per-query ``(index, u)``
    ``(*batch, N)``: ``(*batch, N, D)``, a transposed view of ``(*batch, D, N)``.

    Each coordinate's coefficients are gathered as ``(*batch, N)`` rows, one small gather
    per coefficient, and combined by fused multiply-adds along ``N``: several times faster
    than gathering each query's ``(r, D)`` block and reducing over its tiny axes.
    """
    m, r, D = coef.shape[-3:]
    batch = index.shape[:-1]
    planes = coef.movedim(-3, -1)                                       # (*cb, r, D, m)
    if planes.shape[:-3] != batch:
        planes = planes.expand(*batch, r, D, m)
    coords = []
    for d in range(D):
        acc = torch.gather(planes[..., r - 1, d, :], -1, index)
        for j in range(r - 2, -1, -1):
            acc = torch.addcmul(torch.gather(planes[..., j, d, :], -1, index), acc, u)
        coords.append(acc)
    return torch.stack(coords, -2).transpose(-1, -2)


def _gather_planes(segments: Tensor, index: Tensor) -> Tensor:
    """Each query's segment, coordinates first: ``(*cb, m, r, D)`` and ``index``
    ``(*batch, I)`` -> ``(D, *batch, I, r)``."""
    m, r, D = segments.shape[-3:]
    batch = index.shape[:-1]
    offsets = torch.arange(0, batch.numel() * m, m, device=index.device).reshape(*batch, 1)
    return plane_rows(_planes(segments, batch), index + offsets, r)


def _planes(segments: Tensor, batch: tuple[int, ...]) -> Tensor:
    """``(*cb, m, r, D)`` segments as ``(D, B·m·r)`` coordinate planes, broadcast to
    ``batch``: each curve's segments one after another."""
    m, r, D = segments.shape[-3:]
    # Broadcast to the intervals' batch before moving the coordinates first: an expand after
    # the move would line the batch up with the coordinate axis.
    return segments.expand(*batch, m, r, D).movedim(-1, 0).reshape(D, -1)


def plane_rows(planes: Tensor, rows: Tensor, r: int) -> Tensor:
    """Rows ``rows`` (any shape) of ``r`` numbers of the ``(D, ·)`` `_planes`:
    ``(D, *rows.shape, r)``.

    One ``gather`` of single numbers (the same element index in every plane), so the
    gradient is one ``scatter_add`` of a contiguous source. An ``index_select`` of rows has
    an ``index_add`` for gradient, which on the CPU adds row by row (one kernel call per
    row: 7 ms for 90,000 intervals, a tenth of a training step); gathering ``(r, D)``
    blocks and moving ``D`` first afterwards makes it an ``index_add`` of a permuted
    source, which inductor's multi-threaded CPU code (torch 2.13) writes out of bounds:
    heap corruption (docs/learning.md)."""
    at = (rows * r).unsqueeze(-1) + torch.arange(r, device=rows.device)
    picked = torch.gather(planes, 1, at.reshape(1, -1).expand(planes.shape[0], -1))
    return picked.view(planes.shape[0], *rows.shape, r)


def _gather_segments(segments: Tensor, index: Tensor) -> Tensor:
    """Each query's segment: ``(*cb, m, r, D)`` and ``index`` -> ``(*batch, N, r, D)``.

    ``index`` is ``(N,)`` (shared by the batch) or ``(*batch, N)``. Rows are copied with one
    ``index_select`` on a flattened view, much faster than a broadcasting gather.
    """
    if index.ndim == 1:
        return segments.index_select(-3, index)
    m, r, D = segments.shape[-3:]
    batch = index.shape[:-1]
    if segments.shape[:-3] != batch:
        segments = segments.expand(*batch, m, r, D)
    rows = segments.reshape(-1, r * D)
    offsets = torch.arange(0, rows.shape[0], m, device=index.device).reshape(*batch, 1)
    picked = rows.index_select(0, (index + offsets).reshape(-1))
    return picked.reshape(*batch, index.shape[-1], r, D)


class BezierSpline(PiecewiseBezier):
    """A composite Bezier path of ``m`` segments of one degree sharing end points.

    Args:
        control_points: ``(*batch, degree·m + 1, D)``; segment ``k`` uses points
            ``degree·k .. degree·(k+1)``. A closed path takes ``(*batch, degree·m, D)``:
            its last segment ends at the first point.
        degree: degree of every segment (default 3, cubic).
        closed: the path is a loop (``P(1) = P(0)``; distances may wrap).
        learnable: store the control points as an ``nn.Parameter`` (else a buffer).

    Raises:
        TypeError: non-floating control points, non-int degree, non-bool ``closed``.
        ValueError: a point count that is not ``degree·m + 1`` (open) or ``degree·m``
            (closed) with ``m >= 1``.

    Example:
        >>> square = BezierSpline(torch.tensor([[0., 0.], [1., 0.], [1., 1.], [0., 1.]]),
        ...                       degree=1, closed=True)
        >>> square.num_segments, square(torch.tensor([1.0])).tolist()
        (4, [[0.0, 0.0]])
    """

    RAGGED = (("control_points", 2),)

    def __init__(self, control_points, degree: int = 3, *, closed: bool = False,
                 learnable: bool = False) -> None:
        control_points = self._one_batch("control_points", control_points)
        super().__init__(degree=degree, closed=closed)
        d, closed = self._degree, self._closed
        # A closed path needs a segment that is more than a point: d >= 2 points, and a
        # closed polyline (d = 1) needs two.
        pts = _checked(control_points, min_points=max(d, 2) if closed else d + 1,
                       what=f"(one {'closed ' if closed else ''}degree-{d} segment)")
        n = pts.shape[-2]
        if (n if closed else n - 1) % d:
            form = (f"degree·m (e.g. {d}, {2 * d}, ...) for a closed path" if closed else
                    f"degree·m + 1 (e.g. {d + 1}, {2 * d + 1}, ...)")
            raise ValueError(f"control_points of a degree-{d} BezierSpline must number {form}, "
                             f"got n = {n}")
        self._store("control_points", pts, learnable)

    def segment_control_points(self) -> Tensor:
        pts = self.control_points
        if self._closed:
            pts = torch.cat([pts, pts[..., :1, :]], dim=-2)
        d = self._degree
        # Overlapping windows of d+1 points, stride d: (*batch, m, D, d+1) -> (*batch, m, d+1, D)
        return pts.unfold(-2, d + 1, d).transpose(-1, -2)
