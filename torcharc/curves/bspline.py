"""B-splines and NURBS of any degree, on any knot vector, with derivatives of any order.

Positions, velocities and accelerations come from each knot span's Bezier segment: its
control points are a fixed linear map of the span's ``p + 1`` control points (Bezier
extraction, `bezier_extraction`, made once per knot vector), and a query is then a piecewise
Bezier evaluation. Higher derivatives and traced calls follow *The NURBS Book* (Piegl &
Tiller): the knot span of every query is found with `torch.searchsorted` on the (detached)
knots, the ``p + 1`` non-zero basis functions and their derivatives come from algorithm A2.3
(``DersBasisFuns``), vectorised over all queries at once, and the ``p + 1`` control points of
each query are gathered and contracted. Rational curves (NURBS) are evaluated in homogeneous
coordinates about their first control point and differentiated by the quotient rule
(eq. 4.8, algorithm A4.2).
"""

from __future__ import annotations

import math

import numpy as np
import torch

from .._math import falling_factorial, forward_differences
from .._precision import compute_dtype, guarded
from .._validation import (
    as_float_tensor,
    broadcast_shapes,
    check_finite,
    check_positive_int,
    control_points,
)
from .base import ControlPointCurve, fitted_max_degree, fitted_velocity_polynomial
from .bezier import pieces_at, taylor_shift
from .measuring import is_measured, once

Tensor = torch.Tensor


#: Derivatives up to this order are evaluated from the knot spans' Bezier segments.
_SPAN_MAX_ORDER = 2


def _basis_function_derivatives(knots: Tensor, span: Tensor, u: Tensor, degree: int,
                                order: int) -> Tensor:
    """Non-zero B-spline basis functions and their ``u``-derivatives (NURBS Book A2.3).

    Args:
        knots: ``(m,)`` knot vector (no gradient needed).
        span: ``(*S,)`` long, knot span index ``i`` with ``knots[i] <= u < knots[i+1]``
            (a non-empty span), ``degree <= i``.
        u: ``(*S,)`` knot-domain parameters.
        degree: ``p >= 1``.
        order: highest derivative, ``0 <= order <= p``.

    Returns:
        ``(order + 1, *S, p + 1)``: entry ``[k, ..., j]`` is ``d^k/du^k N_{span-p+j, p}(u)``.
    """
    p = degree
    offsets = torch.arange(1 - p, p + 1, device=span.device)
    kv = knots[span[..., None] + offsets]                 # (*S, 2p): knots[span + j], j=1-p..p

    def knot(j: int) -> Tensor:                           # knots[span + j]
        return kv[..., j + p - 1]

    left = [None] + [u - knot(1 - j) for j in range(1, p + 1)]
    right = [None] + [knot(j) - u for j in range(1, p + 1)]
    # ndu[j][r], r < j: knot differences knots[span+r+1] - knots[span+1-j+r] (> 0 on a
    # non-empty span); ndu[r][j], r <= j: basis functions of degree j.
    ndu: list[list] = [[None] * (p + 1) for _ in range(p + 1)]
    ndu[0][0] = torch.ones_like(u)
    for j in range(1, p + 1):
        saved = torch.zeros_like(u)
        for r in range(j):
            ndu[j][r] = knot(r + 1) - knot(1 - j + r)
            temp = ndu[r][j - 1] / ndu[j][r]
            ndu[r][j] = saved + right[r + 1] * temp
            saved = left[j - r] * temp
        ndu[j][j] = saved
    ders = [[ndu[j][p] for j in range(p + 1)]]
    ders += [[None] * (p + 1) for _ in range(order)]
    for r in range(p + 1):
        a: list[list] = [[None] * (p + 1) for _ in range(2)]
        s1, s2 = 0, 1
        a[0][0] = 1.0
        for k in range(1, order + 1):
            d = 0.0
            rk, pk = r - k, p - k
            if r >= k:
                a[s2][0] = a[s1][0] / ndu[pk + 1][rk]
                d = a[s2][0] * ndu[rk][pk]
            j1 = 1 if rk >= -1 else -rk
            j2 = k - 1 if r - 1 <= pk else p - r
            for j in range(j1, j2 + 1):
                a[s2][j] = (a[s1][j] - a[s1][j - 1]) / ndu[pk + 1][rk + j]
                d = d + a[s2][j] * ndu[rk + j][pk]
            if r <= pk:
                a[s2][k] = -a[s1][k - 1] / ndu[pk + 1][r]
                d = d + a[s2][k] * ndu[r][pk]
            ders[k][r] = d
            s1, s2 = s2, s1
    out = torch.stack([torch.stack(row, dim=-1) for row in ders])   # (order+1, *S, p+1)
    if order:
        factors = torch.tensor([float(math.perm(p, k)) for k in range(order + 1)],
                               dtype=u.dtype, device=u.device)
        out = out * factors.reshape((-1,) + (1,) * (out.ndim - 1))
    return out


def _clamped_uniform_knots(n: int, degree: int, dtype, device) -> Tensor:
    inner = torch.linspace(0.0, 1.0, n - degree + 1, dtype=dtype, device=device)
    return torch.cat([inner[:1].expand(degree), inner, inner[-1:].expand(degree)])


def _periodic_uniform_knots(n: int, degree: int, dtype, device) -> Tensor:
    # n + degree wrapped points need n + 2·degree + 1 knots; the domain is [0, 1].
    steps = torch.arange(-degree, n + degree + 1, dtype=torch.float64, device=device)
    return (steps / n).to(dtype)


class BSpline(ControlPointCurve):
    """A B-spline (or, with ``weights``, a NURBS) curve of any degree on any knot vector.

    ``P(u) = Σ_i N_{i,p}(u) w_i C_i / Σ_i N_{i,p}(u) w_i`` (all ``w_i = 1`` without weights),
    with ``u`` the knot-domain parameter. The curve parameter ``t ∈ [0, 1]`` maps linearly
    onto the valid domain, ``u = knots[p] + t·(knots[n] - knots[p])``, and every derivative
    is taken with respect to ``t`` (the chain-rule factor ``(knots[n] - knots[p])^k`` is
    applied). Any order of derivative is exact: a non-rational spline's derivatives beyond
    its degree are zero; a NURBS's come from the quotient rule on homogeneous coordinates.

    The default knots are clamped and uniform (``p + 1`` copies of 0 and of 1, interior knots
    evenly spaced), so the curve starts at the first control point and ends at the last.

    ``closed=True`` builds a *periodic uniform* B-spline instead: the first ``degree``
    control points are appended again at the end (on the fly, so a learnable tensor keeps one
    copy) and the knots are uniform and unclamped, ``(k - p) / n`` for
    ``k = 0 .. n + 2p``. The result is a closed loop through ``n`` pieces with ``C^(p-1)``
    continuity everywhere, including at ``t = 0 ≡ 1``; it does not pass through its control
    points. Weights, if given, are wrapped the same way.

    Args:
        control_points: ``(*batch, n, D)`` with ``n >= degree + 1``.
        degree: polynomial degree ``p >= 1`` (default 3, cubic).
        knots: ``(n + degree + 1,)`` non-decreasing finite knot vector shared by the batch,
            with a non-empty valid domain ``knots[degree] < knots[n]``; any multiplicity (up
            to ``p + 1``) is allowed. Default: clamped uniform. Not allowed with ``closed``.
        weights: ``(*batch, n)`` positive finite weights; makes the curve a rational NURBS.
        closed: build a periodic closed spline (see above).
        learnable: store control points (and weights) as ``nn.Parameter`` (else buffers);
            knots are always a buffer. Learned weights are not kept positive by the module.

    Raises:
        TypeError: non-floating control points, knots or weights; non-int degree.
        ValueError: degree < 1, fewer than ``degree + 1`` points, NaN/Inf entries, a knot
            count other than ``n + degree + 1``, decreasing knots, an empty domain, knots
            given with ``closed=True``, weights of the wrong shape or not ``> 0``.

    Shape:
        - ``control_points``: ``(*batch, n, D)``; ``knots``: ``(n + degree + 1,)``;
          ``weights``: ``(*batch, n)``.
        - ``t``: ``(N,)`` or ``(*batch, N)``; returns ``(*batch, N, D)``.

    Example:
        >>> pts = torch.tensor([[0., 0.], [1., 2.], [2., -1.], [3., 1.], [4., 0.]])
        >>> curve = BSpline(pts, degree=3)
        >>> curve(torch.tensor([0., 1.]))
        tensor([[0., 0.],
                [4., 0.]])
    """

    RAGGED = (("control_points", 2), ("knots", 1), ("weights", 1))
    #: Per-curve knots of a ragged batch: one knot vector per bucket of equal ones.
    RAGGED_SHARED = ("knots",)

    def __init__(self, control_points, degree: int = 3, knots=None, weights=None, *,
                 closed: bool = False, learnable: bool = False) -> None:
        control_points = self._one_batch("control_points", control_points)
        super().__init__()
        p = check_positive_int("degree", degree)
        pts = _checked_points(control_points, p)
        n = pts.shape[-2]
        # Knots are derived data: kept in float32 for half-precision control points, so the
        # curve is the float32 one of the same points (not one on knots rounded to half).
        dtype, device = compute_dtype(pts.dtype), pts.device
        self._degree = p
        self._closed = bool(closed)
        if self._closed:
            if knots is not None:
                raise ValueError(
                    "knots cannot be given with closed=True: a closed BSpline is periodic on "
                    "uniform knots; pass knots=None, or closed=False for a custom knot vector"
                )
            knot_vec = _periodic_uniform_knots(n, p, dtype, device)
        elif knots is None:
            knot_vec = _clamped_uniform_knots(n, p, dtype, device)
        else:
            knot_vec = _checked_knots(knots, n, p, dtype, device)
        w = None if weights is None else checked_weights(weights, pts)
        self._store("control_points", pts, learnable)
        if w is None:
            self.register_buffer("weights", None)
        else:
            self._store("weights", w, learnable)
        self.register_buffer("knots", knot_vec.contiguous())
        num = n + p if self._closed else n                 # points seen by the evaluator
        k = knot_vec.detach()
        lo, hi = k[p], k[num]
        # Last non-empty span: the largest i with knots[i] < knots[num] (t = 1 belongs to it).
        self._last_span = int(torch.searchsorted(k, hi, right=False)) - 1
        # Knots mapped to t: the span of a query is searched among these, so a breakpoint
        # (one of these very values) lands exactly on the span to its right.
        t_knots = ((k - lo) / (hi - lo)).clamp(0.0, 1.0)
        t_knots[: p + 1], t_knots[num:] = 0.0, 1.0
        breaks = torch.unique(t_knots[(k > lo) & (k < hi)])
        breaks = torch.cat([t_knots[p].reshape(1), breaks, t_knots[num].reshape(1)])
        self.register_buffer("_breakpoints", breaks, persistent=False)
        self.register_buffer("_t_knots", t_knots.contiguous(), persistent=False)

    # ------------------------------------------------------------------ properties
    @property
    def degree(self) -> int:
        """Polynomial degree ``p``."""
        return self._degree

    @property
    def rational(self) -> bool:
        """Whether the curve has weights (is a NURBS)."""
        return self.weights is not None

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def breakpoints(self) -> Tensor:
        """Distinct interior knots mapped to ``t``, plus 0 and 1, shape ``(K + 1,)``."""
        return self._breakpoints

    def extra_repr(self) -> str:
        return (f"batch_shape={tuple(self.batch_shape)}, dim={self.dim}, degree={self.degree}, "
                f"n={self.control_points.shape[-2]}, rational={self.rational}, "
                f"closed={self.closed}")

    # ------------------------------------------------------------------ evaluation
    def _velocity_polynomial(self, lo: Tensor, hi: Tensor) -> Tensor | None:
        # Each knot span is a polynomial of degree p: the velocity's p coefficients on an
        # interval follow from p samples (one Cox–de Boor evaluation for all intervals),
        # where the slow-point search and the tables' speed samples would otherwise
        # evaluate the recurrence at every node and every Newton step. A NURBS is not a
        # polynomial.
        if (self.weights is not None or guarded(self)
                or not 1 <= self._degree <= fitted_max_degree(self.dtype)):
            return None
        if not is_measured(self) or lo.dtype != self.dtype:
            return fitted_velocity_polynomial(self, lo, hi, self._degree)
        # While a call measures the curve (many times: see `measuring`), every knot span's
        # polynomial is fitted once, and an interval's is its span's, Taylor-shifted onto
        # it (as a Bezier path's from its segments').
        edges = self._breakpoints
        spans = once(self, "span_velocity", lambda: fitted_velocity_polynomial(
            self, edges[:-1], edges[1:], self._degree))                   # (D, *batch, S, r)
        span = self._interval_of(lo)
        a, end = (self._local(x, span) for x in (lo, hi))
        D, r = spans.shape[0], spans.shape[-1]
        batch = broadcast_shapes(spans.shape[1:-2], lo.shape[:-1])
        spans = spans.expand(D, *batch, *spans.shape[-2:])
        index = span.unsqueeze(-1).expand(D, *batch, span.shape[-1], r)
        a, end = (x.expand(*batch, x.shape[-1]) for x in (a, end))
        return taylor_shift(torch.gather(spans, -2, index), a, end)

    def _origin(self) -> Tensor:
        """The first control point ``(*batch, 1, D)``: the evaluator's origin."""
        return self.control_points[..., :1, :]

    def _homogeneous_points(self) -> Tensor:
        """Control points seen by the evaluator, about `_origin`: ``(*batch, n', D)``, or for
        a NURBS ``(*batch, n', D+1)``, homogeneous. (The spans' Bezier points are sums of
        control points, rounded to the coordinates' size; about the origin that is the
        curve's own size, and derivatives, their differences, keep the curve's accuracy
        far from the world's origin: see `rational_derivatives`.)"""
        pts = self.control_points - self._origin()
        if self.weights is not None:
            w = self.weights[..., None]
            pts = torch.cat([pts * w, w], dim=-1)
        if self._closed:
            pts = torch.cat([pts, pts[..., : self._degree, :]], dim=-2)
        return pts

    def _derivatives(self, t: Tensor, order: int) -> list[Tensor]:
        if not self._spans_apply() or order > _SPAN_MAX_ORDER:
            derivs = self._cox_de_boor(t, order)
        else:
            derivs = self._span_derivatives(t, range(order + 1))
        if self.weights is None:
            return [derivs[0] + self._origin(), *derivs[1:]]
        return rational_derivatives(derivs, order, self._origin())

    def _derivative(self, t: Tensor, k: int) -> Tensor:
        if self.weights is None and k <= _SPAN_MAX_ORDER and self._spans_apply():
            value = self._span_derivatives(t, [k])[0]
            return value + self._origin() if k == 0 else value
        return self._derivatives(t, k)[k]

    def _spans_apply(self) -> bool:
        """Whether this call may evaluate through the span segments: not when traced (the
        extraction reads the knots back to the host and keeps Python-side state), nor when
        the knots are transformed by torch.func (``vmap`` over them: there is no host copy
        to read)."""
        return not (torch.compiler.is_compiling()
                    or torch._C._functorch.is_functorch_wrapped_tensor(self.knots))

    def _interval_of(self, t: Tensor) -> Tensor:
        """Index of the interval between breakpoints that holds each ``t`` (a breakpoint
        belongs to the interval on its right, ``t = 1`` to the last), the same shape."""
        breaks = self._breakpoints
        return (torch.searchsorted(breaks, t.detach().contiguous(), right=True) - 1).clamp_(
            0, breaks.shape[0] - 2)

    def _local(self, t: Tensor, index: Tensor) -> Tensor:
        """``t``'s parameter in its interval ``index``, kept on ``[0, 1]`` by a rounding's
        worth at most (its gradient, ``1/width``, kept)."""
        breaks = self._breakpoints
        start = breaks[index]
        u = (t - start) / (breaks[index + 1] - start)
        return u + (u.detach().clamp(0.0, 1.0) - u.detach())

    # Every knot span is a polynomial of degree p: its Bezier control points, a fixed
    # linear map of the span's p + 1 control points (Bezier extraction), make positions,
    # velocities and accelerations piecewise Bezier evaluations, a dozen tensor operations
    # where the Cox–de Boor recurrence takes ~200 (its triangle of basis functions is
    # unrolled in Python). Higher orders come from the recurrence: the k-th forward
    # difference of Bezier points cancels, losing ~2^k roundings of the points' size
    # (measured at degree 10: 1e-11 of the 4th derivative, 3e-7 of the 10th, where the
    # recurrence's derivative basis stays at 1e-15).
    def _extraction(self) -> tuple[Tensor, Tensor]:
        """``(spans (S,), matrices (S, p+1, p+1))``: the knot span of each interval between
        breakpoints and its extraction matrix, ``segment = matrix @ points[span-p..span]``;
        made from the knots at first use and kept while the knots stay the same tensor."""
        knots = self.knots
        try:
            version = knots._version
        except RuntimeError:                  # an inference tensor has no version counter
            version = None
        # Kept with the very knot tensor it was made from (a move to another dtype or
        # device makes a new one) and its version (an in-place edit bumps it).
        kept = self.__dict__.get("_extraction_kept")
        if kept is not None and kept[0] is knots and kept[1] == version:
            return kept[2]
        breaks = self._breakpoints
        # The span the recurrence would pick at each interval's start (a breakpoint lands on
        # the span to its right), so both evaluations agree on every interval.
        spans = (torch.searchsorted(self._t_knots, breaks[:-1].contiguous(), right=True)
                 - 1).clamp_(self._degree, self._last_span)
        # (Rounded on the host, then moved: a device may have no float64.)
        matrices = bezier_extraction(knots, spans, self._degree)
        value = spans, matrices.to(knots.dtype).to(knots.device)
        self.__dict__["_extraction_kept"] = (knots, version, value)
        return value

    def _span_segments(self) -> Tensor:
        """Bezier control points of every interval between breakpoints, of the homogeneous
        points for a NURBS: ``(*batch, S, p + 1, E)``."""
        spans, matrices = self._extraction()
        p = self._degree
        windows = self._homogeneous_points().unfold(-2, p + 1, 1).transpose(-1, -2)
        return torch.matmul(matrices, windows.index_select(-3, spans - p))

    def _span_derivatives(self, t: Tensor, orders) -> list[Tensor]:
        """``d^k/dt^k`` of the (homogeneous) curve at ``t`` from its span segments, for each
        ``k`` of ``orders`` (the segments, spans and local parameters made once)."""
        p = self._degree
        segments = once(self, "span_segments", self._span_segments)
        breaks = self._breakpoints
        index = self._interval_of(t)
        u = self._local(t, index)
        out = []
        for k in orders:
            if k > p:
                shape = broadcast_shapes(segments.shape[:-3], t.shape[:-1])
                out.append(segments.new_zeros(*shape, t.shape[-1], segments.shape[-1]))
                continue
            diffs = forward_differences(segments, k)
            if k:
                # d/dt = (1/width) d/du on each interval, with the Bezier derivative's
                # p!/(p-k)!.
                scale = falling_factorial(p, k) / (breaks[1:] - breaks[:-1]) ** k
                diffs = diffs * scale[:, None, None]
            out.append(pieces_at(diffs, index, u))
        return out

    def _cox_de_boor(self, t: Tensor, order: int) -> list[Tensor]:
        """Derivatives ``0..order`` of the (homogeneous) curve by the recurrence itself."""
        p = self._degree
        knots = self.knots.detach()
        num = knots.shape[0] - p - 1
        lo, hi = knots[p], knots[num]
        scale = hi - lo
        span = torch.searchsorted(self._t_knots, t.detach().contiguous(), right=True) - 1
        span = span.clamp_(p, self._last_span)
        u = lo + t * scale
        # Onto the span's own knot interval (a rounding error at most, du/dt kept).
        u = u + (torch.minimum(torch.maximum(u.detach(), knots[span]), knots[span + 1])
                 - u.detach())
        n_basis = min(order, p)
        basis = _basis_function_derivatives(knots, span, u, p, n_basis)   # (K, *S, p+1)
        if n_basis:
            powers = scale ** torch.arange(n_basis + 1, dtype=u.dtype, device=u.device)
            basis = basis * powers.reshape((-1,) + (1,) * (basis.ndim - 1))

        ctrl = self._homogeneous_points()                                 # (*cb, n', E)
        index = span[..., None] + torch.arange(-p, 1, device=span.device)  # (*S, p+1)
        if t.ndim == 1:
            gathered = ctrl.index_select(-2, index.reshape(-1))
        else:
            lead = t.ndim - 1 - (ctrl.ndim - 2)
            ctrl = ctrl.reshape((1,) * lead + ctrl.shape)
            gathered = torch.take_along_dim(ctrl, index.reshape(*index.shape[:-2], -1, 1),
                                            dim=-2)
        gathered = gathered.reshape(*gathered.shape[:-2], t.shape[-1], p + 1, ctrl.shape[-1])
        # Contract (K, ..., N, 1, p+1) @ (*B, N, p+1, E) -> (K, *B, N, E).
        extra = gathered.ndim - 2 - t.ndim
        basis = basis.reshape(basis.shape[:1] + (1,) * extra + basis.shape[1:])
        values = torch.matmul(basis.unsqueeze(-2), gathered).squeeze(-2)
        derivs = list(values.unbind(0))
        return derivs + [torch.zeros_like(derivs[0]) for _ in range(order - n_basis)]


def bezier_extraction(knots: Tensor, spans: Tensor, degree: int) -> Tensor:
    """Bezier extraction matrices ``(S, p + 1, p + 1)`` of the knot spans ``spans`` ``(S,)``
    (non-empty, ``p <= span``): entry ``[i, m, j]`` is the weight of control point
    ``span_i - p + j`` in the ``m``-th Bezier control point of span ``i``.

    The ``m``-th Bezier point of a span ``[a, b]`` is the spline's blossom at ``p - m``
    copies of ``a`` and ``m`` of ``b`` (Ramshaw), which de Boor's triangle evaluates with one
    argument per level; run on unit vectors it gives the weights. Every step is a convex
    combination (each argument lies in the span), so the weights are exact to a few
    roundings at any degree, where a Taylor expansion at the span's start loses digits
    (1e-12 at degree 10, measured). Computed in float64 on the CPU (and returned there),
    once per knot vector.
    """
    p = degree
    # (NumPy: a few dozen operations on arrays of a few numbers, made once per knot vector,
    # cost a tenth of what tensor operations cost there.)
    k = knots.detach().to("cpu", torch.float64).numpy()
    span = spans.detach().cpu().numpy()
    a, b = k[span], k[span + 1]                                       # (S,)
    # Argument of each level for each Bezier point: a for the first p - m levels, then b.
    first = np.arange(p)[None, :] < (p - np.arange(p + 1))[:, None]   # (p+1, p)
    x = np.where(first, a[:, None, None], b[:, None, None])           # (S, p+1, p)
    d = [np.broadcast_to(row, (span.shape[0], p + 1, p + 1)) for row in np.eye(p + 1)]
    for r in range(1, p + 1):
        for j in range(p, r - 1, -1):                # descending: d[j - 1] is still level r-1
            lo, hi = k[span - p + j], k[span + j + 1 - r]
            alpha = ((x[..., r - 1] - lo[:, None]) / (hi - lo)[:, None])[..., None]
            d[j] = d[j - 1] + alpha * (d[j] - d[j - 1])
    return torch.from_numpy(np.ascontiguousarray(d[p]))


def rational_derivatives(homogeneous: list[Tensor], order: int,
                         origin: Tensor | None = None) -> list[Tensor]:
    """Derivatives ``0..order`` of a rational curve from those of its homogeneous form
    ``(w·(C - origin), w)`` ``(..., D + 1)``, by the quotient rule
    ``C^(k) = (A^(k) - Σ_{i=1..k} C(k,i) w^(i) C^(k-i)) / w`` (NURBS Book 4.8), the
    position then moved back by ``origin`` (broadcast against it).

    The quotient rule cancels: its terms are the size of the coordinates, its result that
    of the curve. About an origin on the curve's control polygon (its first point) the
    coordinates are the curve's own size, so a curve far from the world's origin (1 long
    at 2e8) keeps its derivatives to rounding of its size, not of 2e8's."""
    a = [h[..., :-1] for h in homogeneous]
    w = [h[..., -1:] for h in homogeneous]
    out: list[Tensor] = []
    for k in range(order + 1):
        v = a[k]
        for i in range(1, k + 1):
            v = v - math.comb(k, i) * w[i] * out[k - i]
        out.append(v / w[0])
    if origin is not None:
        out[0] = out[0] + origin
    return out


# ---------------------------------------------------------------------- validation
def _checked_points(value, degree: int) -> Tensor:
    return control_points("control_points", value, min_points=degree + 1,
                          what=f"(a degree-{degree} BSpline needs n >= degree + 1)")


def _checked_knots(value, n: int, degree: int, dtype, device) -> Tensor:
    knots = as_float_tensor("knots", value, dtype=dtype, device=device)
    expected = n + degree + 1
    if knots.ndim != 1:
        raise ValueError(
            f"knots must be a 1-D tensor shared by the batch, of length n + degree + 1 = "
            f"{expected}, got shape {tuple(knots.shape)}"
        )
    if knots.shape[0] != expected:
        raise ValueError(
            f"knots must have n + degree + 1 = {n} + {degree} + 1 = {expected} entries for "
            f"{n} control points of degree {degree}, got {knots.shape[0]}"
        )
    check_finite("knots", knots)
    drops = torch.nonzero(knots[1:] < knots[:-1])
    if drops.numel():
        i = int(drops[0, 0])
        raise ValueError(
            f"knots must be non-decreasing, but knots[{i}] = {float(knots[i])} > "
            f"knots[{i + 1}] = {float(knots[i + 1])}"
        )
    if not bool(knots[degree] < knots[n]):
        raise ValueError(
            f"knots must leave a non-empty valid domain knots[degree] < knots[n], got "
            f"knots[{degree}] = {float(knots[degree])} and knots[{n}] = {float(knots[n])}"
        )
    return knots


def checked_weights(value, pts: Tensor) -> Tensor:
    """``weights=`` of control points ``pts`` ``(*batch, n, D)``: finite, ``> 0``, shape
    ``(*batch, n)``, in ``pts``' dtype and device; else TypeError/ValueError."""
    w = as_float_tensor("weights", value, dtype=pts.dtype, device=pts.device)
    if w.shape != pts.shape[:-1]:
        raise ValueError(
            f"weights must have shape (*batch, n) = {tuple(pts.shape[:-1])} matching "
            f"control_points of shape {tuple(pts.shape)}, got shape {tuple(w.shape)}"
        )
    check_finite("weights", w)
    if w.numel() and not bool((w > 0).all()):
        raise ValueError(
            f"weights must be > 0, got {int((w <= 0).sum())} entries <= 0 "
            f"(smallest {float(w.min())})"
        )
    return w
