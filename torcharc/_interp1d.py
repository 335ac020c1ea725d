"""One-dimensional piecewise interpolation on batched keys: bracketing, linear, cubic Hermite.

Keys are knots ``x_k`` (strictly increasing) with values ``y_k``; speed profiles (times to
distances) and distance-keyed data (distances to values) both interpolate through here.
Searches run on detached values; gradients flow through the interpolation formulas to the
knots, the values and the query points.

Shape:
    - ``knots``: ``(K,)`` shared, or ``(*batch, K)``.
    - ``values``, ``slopes``: ``(K, C)`` or ``(*batch, K, C)``: ``C`` channels per key (use
      ``C = 1`` for scalars).
    - ``x``: ``(N,)`` or ``(*batch, N)``.
    - results: ``(*batch, N, C)``, ``batch`` broadcast over all inputs.
"""

from __future__ import annotations

import torch

from ._validation import broadcast_shapes

Tensor = torch.Tensor

__all__ = ["central_slopes", "hermite", "interval", "linear", "linear_integral",
           "pchip_slopes", "step", "take"]


def _insertion(knots: Tensor, x: Tensor) -> Tensor:
    """Number of knots ``<= x``, ``(*batch, N)`` (``searchsorted`` with ``right=True``)."""
    dtype = torch.promote_types(knots.dtype, x.dtype)
    knots, x = knots.detach().to(dtype), x.detach().to(dtype)
    if knots.ndim > 1 or x.ndim > 1:
        batch = broadcast_shapes(knots.shape[:-1], x.shape[:-1])
        knots = knots.expand(*batch, knots.shape[-1])
        x = x.expand(*batch, x.shape[-1])
    return torch.searchsorted(knots.contiguous(), x.contiguous(), right=True)


def interval(knots: Tensor, x: Tensor) -> Tensor:
    """Index ``k`` of the interval with ``x_k <= x < x_{k+1}``, clamped to ``[0, K - 2]``.

    Points before the first knot get the first interval and points at or after the last
    knot the last one, so interpolation formulas clamped to ``[0, 1]`` hold the end values.

    Returns:
        ``(*batch, N)`` integer indices (``batch`` of ``knots`` and ``x``).
    """
    return (_insertion(knots, x) - 1).clamp_(0, knots.shape[-1] - 2)


def take(values: Tensor, idx: Tensor) -> Tensor:
    """``values`` at key indices ``idx``: ``(*batch, K, C)`` and ``(*batch, N)`` to
    ``(*batch, N, C)``."""
    if values.ndim == 2:
        return values[idx]
    batch = broadcast_shapes(values.shape[:-2], idx.shape[:-1])
    values = values.expand(*batch, *values.shape[-2:])
    idx = idx.expand(*batch, idx.shape[-1])
    return values.gather(-2, idx[..., None].expand(*idx.shape, values.shape[-1]))


def _knots_at(knots: Tensor, idx: Tensor) -> Tensor:
    return take(knots[..., None], idx)[..., 0]


def _local(knots: Tensor, x: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Interval ``k``, its start ``x_k``, width ``h`` and ``u = (x - x_k)/h`` in ``[0, 1]``."""
    idx = interval(knots, x)
    x0 = _knots_at(knots, idx)
    h = _knots_at(knots, idx + 1) - x0
    return idx, x0, h, ((x - x0) / h).clamp(0.0, 1.0)


def step(knots: Tensor, values: Tensor, x: Tensor) -> Tensor:
    """The value of the last key at or before ``x`` (the first key's before it); ``K >= 1``."""
    return take(values, (_insertion(knots, x) - 1).clamp_(0, knots.shape[-1] - 1))


def linear(knots: Tensor, values: Tensor, x: Tensor) -> Tensor:
    """Piecewise-linear interpolation, holding the end values outside the knots (as
    ``numpy.interp``); ``K >= 2``."""
    idx, _, _, u = _local(knots, x)
    y0 = take(values, idx)
    return y0 + u[..., None] * (take(values, idx + 1) - y0)


def linear_integral(knots: Tensor, values: Tensor, x: Tensor) -> Tensor:
    """``∫_{x_0}^{x} y(ξ) dξ`` of the piecewise-linear interpolant, exactly; ``x`` is clamped
    to ``[x_0, x_{K-1}]`` (0 before the keys, the whole area after them); ``K >= 2``.

    On interval ``k``, with ``w = x - x_k``: ``A_k + y_k·w + (y_{k+1} - y_k)·w² / (2h)``, where
    ``A_k`` is the trapezoid area of the intervals before it.
    """
    h = torch.diff(knots, dim=-1)[..., None]                               # (*, K-1, 1)
    area = 0.5 * h * (values[..., 1:, :] + values[..., :-1, :])
    cumulative = torch.cat([torch.zeros_like(area[..., :1, :]), area.cumsum(-2)], dim=-2)
    idx, _, width, u = _local(knots, x)
    w = (u * width)[..., None]
    y0 = take(values, idx)
    slope = (take(values, idx + 1) - y0) / width[..., None]
    return take(cumulative, idx) + y0 * w + 0.5 * slope * w * w


def hermite(knots: Tensor, values: Tensor, slopes: Tensor, x: Tensor, *,
            derivative: bool = False) -> Tensor:
    """Cubic Hermite interpolant through ``(x_k, y_k)`` with slopes ``m_k`` (or its
    derivative ``dy/dx``); ``x`` is clamped to ``[x_0, x_{K-1}]``; ``K >= 2``.

    With ``u = (x - x_k)/h``: ``y = h00(u) y_k + h10(u) h m_k + h01(u) y_{k+1} + h11(u) h m_{k+1}``.
    """
    idx, _, h, u = _local(knots, x)
    u, h = u[..., None], h[..., None]
    y0, y1 = take(values, idx), take(values, idx + 1)
    m0, m1 = take(slopes, idx), take(slopes, idx + 1)
    u2 = u * u
    if derivative:
        return (6 * u2 - 6 * u) * (y0 - y1) / h + (3 * u2 - 4 * u + 1) * m0 + (3 * u2 - 2 * u) * m1
    u3 = u2 * u
    return ((2 * u3 - 3 * u2 + 1) * y0 + (u3 - 2 * u2 + u) * h * m0
            + (-2 * u3 + 3 * u2) * y1 + (u3 - u2) * h * m1)


def central_slopes(knots: Tensor, values: Tensor) -> Tensor:
    """Catmull-Rom slopes ``m_k = (y_{k+1} - y_{k-1}) / (x_{k+1} - x_{k-1})``, one-sided at the
    ends (indices clamped to ``[0, K - 1]``); ``K >= 2``. Returns ``(*batch, K, C)``."""
    k = knots.shape[-1]
    nxt = torch.arange(1, k + 1, device=knots.device).clamp_(max=k - 1)
    prv = torch.arange(-1, k - 1, device=knots.device).clamp_(min=0)
    dx = (knots[..., nxt] - knots[..., prv])[..., None]
    return (values[..., nxt, :] - values[..., prv, :]) / dx


def pchip_slopes(knots: Tensor, values: Tensor, *, rest_ends: bool = False) -> Tensor:
    """Monotone slopes of the PCHIP interpolant (Fritsch-Carlson inside, Fritsch-Butland's
    one-sided three-point ends), as SciPy's ``PchipInterpolator``; ``K >= 2``.

    Where consecutive secants change sign (or one is zero) the slope is 0; elsewhere it is
    their weighted harmonic mean, so the interpolant never overshoots the keys.
    ``rest_ends=True`` sets the first and last slope to 0. Returns ``(*batch, K, C)``.
    """
    h = torch.diff(knots, dim=-1)[..., None]                               # (*, K-1, 1)
    delta = torch.diff(values, dim=-2) / h                                 # (*, K-1, C)
    h, delta = torch.broadcast_tensors(h, delta)
    if h.shape[-2] == 1:
        m = torch.cat([delta, delta], dim=-2)
    else:
        d0, d1 = delta[..., :-1, :], delta[..., 1:, :]
        h0, h1 = h[..., :-1, :], h[..., 1:, :]
        w1, w2 = 2.0 * h1 + h0, h1 + 2.0 * h0
        same = (d0 * d1) > 0
        one = torch.ones_like(d0)
        inner = (w1 + w2) / (w1 / torch.where(same, d0, one) + w2 / torch.where(same, d1, one))
        inner = torch.where(same, inner, torch.zeros_like(inner))

        def end(ha, hb, da, db):
            d = ((2.0 * ha + hb) * da - ha * db) / (ha + hb)
            d = torch.where(torch.sign(d) != torch.sign(da), torch.zeros_like(d), d)
            clip = (torch.sign(da) != torch.sign(db)) & (d.abs() > 3.0 * da.abs())
            return torch.where(clip, 3.0 * da, d)

        first = end(h[..., :1, :], h[..., 1:2, :], delta[..., :1, :], delta[..., 1:2, :])
        last = end(h[..., -1:, :], h[..., -2:-1, :], delta[..., -1:, :], delta[..., -2:-1, :])
        m = torch.cat([first, inner, last], dim=-2)
    if rest_ends:
        zero = torch.zeros_like(m[..., :1, :])
        m = torch.cat([zero, m[..., 1:-1, :], zero], dim=-2)
    return m
