"""Closest point on a curve to query points: global search, then safeguarded Newton."""

from __future__ import annotations

from typing import NamedTuple

import torch

from .._math import safe_norm
from .._queries import check_curve
from .._validation import as_float_tensor, broadcast_shapes, check_finite, check_positive_int
from ..arclength.pieces import piece_grid
from ..arclength.table import ArcLengthTable
from ..curves.base import Curve
from ..entry import arc_length

Tensor = torch.Tensor

__all__ = ["ClosestPoint", "closest_point"]


class ClosestPoint(NamedTuple):
    """The closest point on each curve to each query point.

    Shape:
        - ``point``: ``(*batch, Q, D)``.
        - ``t``, ``s``, ``distance``: ``(*batch, Q)``.
    """

    point: Tensor
    t: Tensor
    s: Tensor
    distance: Tensor


def _dot(a: Tensor, b: Tensor) -> Tensor:
    return (a * b).sum(-1)


def _search(curve: Curve, q: Tensor, samples: int, candidates: int, max_iter: int,
            tol: float) -> Tensor:
    """Detached global search and Newton refinement; returns ``t`` ``(*batch, Q)``."""
    batch, (nq, dim) = q.shape[:-2], q.shape[-2:]
    grid = piece_grid(curve.breakpoints.to(curve.dtype), samples)        # (K,) or (*batch, K)
    k = grid.shape[-1]
    gx = curve(grid).expand(*batch, k, dim)                               # (*batch, K, D)
    grid = grid.expand(*batch, k)
    a, ab = gx[..., :-1, :], torch.diff(gx, dim=-2)                       # (*batch, K-1, D)
    rel = q[..., :, None, :] - a[..., None, :, :]                         # (*batch, Q, K-1, D)
    len2 = _dot(ab, ab)[..., None, :]
    w = (_dot(rel, ab[..., None, :, :]) / torch.where(len2 > 0, len2, torch.ones_like(len2))
         ).clamp(0.0, 1.0)
    gap = rel - w[..., None] * ab[..., None, :, :]
    c = min(candidates, k - 1)
    j = torch.topk(_dot(gap, gap), c, dim=-1, largest=False).indices     # (*batch, Q, c)

    def at(index: Tensor) -> Tensor:                      # grid values at (*batch, Q, c)
        return grid.gather(-1, index.flatten(-2)).reshape(index.shape)

    t = torch.lerp(at(j), at(j + 1), w.gather(-1, j))
    lo0, hi0 = at((j - 1).clamp(min=0)), at((j + 2).clamp(max=k - 1))
    t, lo0, hi0 = (x.reshape(*batch, nq * c) for x in (t, lo0, hi0))
    qr = q[..., :, None, :].expand(*batch, nq, c, dim).reshape(*batch, nq * c, dim)

    def residual(tt: Tensor) -> tuple[Tensor, Tensor]:
        p, v, acc = curve.derivatives(tt, 2)
        r = p - qr
        return _dot(r, v), _dot(v, v) + _dot(r, acc)

    lo, hi = lo0.clone(), hi0.clone()
    (f_lo, d_lo), (f_hi, d_hi) = residual(lo0), residual(hi0)
    bracket = (f_lo < 0) & (f_hi > 0)

    def newton_from(x: Tensor, fx: Tensor, dx: Tensor) -> Tensor:
        return torch.where(dx > 0, x - fx / torch.where(dx > 0, dx, torch.ones_like(dx)),
                           torch.full_like(x, float("nan")))

    for _ in range(max_iter):
        f, fp = residual(t)
        below, above = bracket & (f < 0), bracket & (f > 0)
        lo, f_lo, d_lo = (torch.where(below, a, b) for a, b in ((t, lo), (f, f_lo), (fp, d_lo)))
        hi, f_hi, d_hi = (torch.where(above, a, b) for a, b in ((t, hi), (f, f_hi), (fp, d_hi)))
        newton = newton_from(t, f, fp)
        ok = (newton > lo) & (newton < hi)
        # In a bracket, fall back to Newton from its end nearer the root, then the secant,
        # then bisection; without a bracket, to the clamped Newton step or the downhill end.
        near_lo = f_lo.abs() <= f_hi.abs()
        from_end = torch.where(near_lo, newton_from(lo, f_lo, d_lo), newton_from(hi, f_hi, d_hi))
        end_ok = (from_end >= lo) & (from_end <= hi)
        den = f_hi - f_lo
        secant = lo - f_lo * (hi - lo) / torch.where(den > 0, den, torch.ones_like(den))
        secant_ok = (den > 0) & (secant > lo) & (secant < hi)
        in_bracket = torch.where(end_ok, from_end,
                                 torch.where(secant_ok, secant, 0.5 * (lo + hi)))
        free = torch.where(fp > 0, newton, torch.where(f > 0, lo0, hi0))
        new = torch.where(ok, newton, torch.where(bracket, in_bracket, free))
        new = torch.minimum(torch.maximum(new, lo0), hi0)
        step = (new - t).abs()
        t = new
        if not bool((step > tol).any()):
            break
    cand = torch.stack([t, lo0, hi0], dim=-1).reshape(*batch, nq, 3 * c)
    p = curve(cand.reshape(*batch, -1)).reshape(*cand.shape, dim)
    best = _dot(p - q[..., None, :], p - q[..., None, :]).argmin(-1)
    return cand.gather(-1, best[..., None])[..., 0]


def closest_point(curve: Curve, points, *, samples: int = 16, candidates: int = 4,
                  table: ArcLengthTable | None = None, max_iter: int = 30,
                  tol: float | None = None) -> ClosestPoint:
    """Closest point of each curve to each query point, with its ``t``, ``s`` and distance.

    1. **Global search.** The curve is sampled at ``samples`` uniform steps per piece
       (between [`breakpoints`][torcharc.Curve.breakpoints]); each query is projected onto every
       chord of that polyline; the ``candidates`` nearest chords each give a start ``t_0``
       and a bracket reaching one step beyond the chord on either side.
    2. **Safeguarded Newton** on ``f(t) = (P(t) - q)·P'(t) = 0`` with
       ``f'(t) = ‖P'‖² + (P - q)·P''``: a step that leaves the bracket, or where ``f' <= 0``,
       is replaced by a Newton step from the bracket end nearer the root (the bracket is
       kept with ``f(lo) < 0 < f(hi)``), the secant of the bracket, or bisection; where ``f``
       does not change sign, by the clamped step or the end downhill.
    3. The best of the Newton results and bracket ends of all candidates is returned (so
       a closed curve's seam, or two nearly equidistant branches, are both examined).

    The search is a local refinement of a global sampling: choose ``samples`` so that the
    polyline resolves the curve's features at the scale of the queries' distances.
    Gradients: the result ``t`` is re-attached as the implicit function of
    ``f(t; q, θ) = 0`` to second order, so the point, distance and ``s`` are differentiable in
    the query points and the curve's parameters, twice (Hessians and Hessian-vector products
    are right); at an end of the curve ``t`` is constant.

    Args:
        curve: a [`Curve`][torcharc.Curve].
        points: query points ``(Q, D)`` shared by the batch, ``(*batch, Q, D)``, or ``(D,)``.
        samples: global-search steps per curve piece, ``>= 1``.
        candidates: nearest chords refined per query, ``>= 1``.
        table: an [`ArcLengthTable`][torcharc.ArcLengthTable] of ``curve`` to read ``s`` from
            (default: ``s`` by adaptive quadrature, [`torcharc.arc_length`][torcharc.arc_length]).
        max_iter: Newton iterations at most (stops early once every ``|Δt| <= tol``).
        tol: step tolerance in ``t`` (default ``16·eps`` of the dtype).

    Returns:
        [`ClosestPoint`][torcharc.geometry.ClosestPoint] ``(point, t, s, distance)``.

    Raises:
        TypeError: ``curve`` not a Curve, non-floating points, non-int ``samples``,
            ``candidates`` or ``max_iter``.
        ValueError: points whose last dimension is not ``curve.dim``, whose batch does not
            broadcast to the curve's, NaN/Inf points, ``samples``, ``candidates`` or
            ``max_iter`` below 1.

    Example:
        >>> curve = torcharc.Circle(torch.tensor(1.0, dtype=torch.float64))
        >>> hit = closest_point(curve, torch.tensor([[2.0, 0.0]], dtype=torch.float64))
        >>> hit.distance
        tensor([1.], dtype=torch.float64)
    """
    check_curve(curve)
    samples = check_positive_int("samples", samples)
    max_iter = check_positive_int("max_iter", max_iter)
    candidates = check_positive_int("candidates", candidates)
    q = as_float_tensor("points", points, dtype=curve.dtype,
                        device=None if isinstance(points, Tensor) else curve.device)
    if q.device != curve.device:
        raise ValueError(f"points are on {q.device} but the curve is on {curve.device}")
    single = q.ndim == 1
    if single:
        q = q[None]
    if q.ndim < 2 or q.shape[-1] != curve.dim:
        raise ValueError(f"points must have shape (Q, D), (*batch, Q, D) or (D,) with "
                         f"D = {curve.dim}, got {tuple(q.shape)}")
    check_finite("points", q)
    batch = tuple(curve.batch_shape)
    try:
        out = broadcast_shapes(q.shape[:-2], batch)
    except RuntimeError:
        out = None
    if out != torch.Size(batch):
        raise ValueError(f"points must have batch shape broadcasting to the curve's {batch}, "
                         f"got shape {tuple(q.shape)}")
    q = q.expand(*batch, *q.shape[-2:])
    tol = 16 * torch.finfo(curve.dtype).eps if tol is None else float(tol)

    with torch.no_grad():
        t = _search(curve, q.detach(), samples, candidates, max_iter, tol)

    # Re-attach gradients by the implicit function t(q, θ) of f(t; q, θ) = (P - q)·P' = 0:
    # with h = -(f - f*)/f' (zero in value), t = t* + h - (f''/2f')·h² has the implicit
    # function's first and second derivatives (f''/f' taken without gradient), and the point
    # P(t*) + P'·δ + ½P''·δ² those of P(t(q, θ)); so Hessians and Hessian-vector products of
    # anything built on the result are right, not only gradients.
    p, v, acc = curve.derivatives(t, 2)
    r = p - q
    f = _dot(r, v)
    fp = _dot(v, v) + _dot(r, acc)
    interior = (t > 0) & (t < 1) & (fp.detach() > 0)
    safe_fp = torch.where(interior, fp, torch.ones_like(fp))
    ratio = f / safe_fp
    h = torch.where(interior, -(ratio - ratio.detach()), torch.zeros_like(ratio))
    delta = h
    if h.requires_grad:
        # The curvature term is a constant of the attach: its jerk is evaluated without a
        # graph, and only when something is differentiated.
        with torch.no_grad():
            jerk = curve.derivatives(t, 3)[3]
            fpp = 3 * _dot(v, acc) + _dot(r, jerk)
            curl = torch.where(interior, fpp / (2 * safe_fp), torch.zeros_like(fpp))
        delta = h - curl * h * h
    t = t + delta
    d = delta[..., None]
    point = p + v * d + 0.5 * acc * d * d
    s = table.s_of_t(t) if table is not None else arc_length(curve, t)
    distance = safe_norm(point - q)
    if single:
        return ClosestPoint(point[..., 0, :], t[..., 0], s[..., 0], distance[..., 0])
    return ClosestPoint(point, t, s, distance)
