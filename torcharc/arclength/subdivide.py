"""Split intervals into as many equal parts as their measured errors ask for, in one step.

Adaptive refinement by bisection needs one round per halving; when the error's order in the
interval width is known, the parts each interval needs follow from one measurement. Both the
table (Hermite interpolation, error ``~ h^4``) and the adaptive quadrature (Gauss–Legendre,
error ``~ h^(2n)``) lay out their intervals this way, then bisect what the prediction missed.
"""

from __future__ import annotations

import torch

Tensor = torch.Tensor


def parts_needed(err: Tensor, budget: Tensor, order: int) -> Tensor:
    """Equal parts each interval needs for its error to fall within ``budget`` when the
    error falls as ``h^order``: ``ceil(1.25·(err/budget)^(1/order))``, at least 1 (float,
    shapes broadcast)."""
    ratio = err / budget.clamp_min(torch.finfo(err.dtype).tiny)
    return torch.ceil(1.25 * ratio.clamp_min(0.0) ** (1.0 / order)).clamp_min(1.0)


def cut_fraction(q: Tensor, n: Tensor, grading: Tensor) -> Tensor:
    """How far along its interval the ``q``-th of ``n`` cuts lies (``q = 0 .. n``, floats,
    shapes broadcast): ``q/n`` where ``grading`` is 0; graded geometrically towards the
    start where it is 1 (cuts at ``2^(q - n)``, ``q >= 1``: widths ``2^-k``, so that many
    halvings at once), towards the end where it is 2 (mirrored)."""
    start = torch.where(q > 0, torch.exp2(q - n), torch.zeros_like(q))
    end = torch.where(q < n, 1 - torch.exp2(-q), torch.ones_like(q))
    return torch.where(grading == 1, start, torch.where(grading == 2, end, q / n))


def subdivide(knots: Tensor, err: Tensor, budget: Tensor | None, max_size: int, order: int,
              *, total: int | None = None, graded: Tensor | None = None) -> Tensor:
    """Subdivide every interval into the number of equal parts its error asks for.

    Args:
        knots: sorted interval ends ``(*batch, I + 1)``.
        err: each interval's error ``(*batch, I)``; ``budget``: what each may keep
            (broadcasting against ``err``).
        max_size: cap on intervals per curve.
        order: the error falls as ``h^order`` when an interval is split into parts of
            width ``h``, so interval ``i`` needs ``(err_i / budget)^(1/order)`` parts
            (times a safety factor of 1.25).

        total: a fixed number of intervals per curve (``budget`` is then unused): the
            counts equidistribute the predicted error, ``(err_i)^(1/order)`` parts per
            unit, with at least one part per interval. The shape is then known before the
            errors are, and nothing is read back from the device.

    Returns:
        the new knots ``(*batch, K + 1)``, the old ones among them. Counts are scaled so
            every curve of the batch gets the same total, the largest any curve needs (or
            ``total``), and the spare parts go to the intervals the rounding shortchanged most.
        graded: optional ``(*batch, I)`` int, per interval: 0 for equal parts, 1 or 2 for
            parts graded geometrically towards its start or its end (widths ``2^-k`` of the
            interval, the last part as wide as the one before: for an interval next to a
            slow point, where the speed varies on a scale that shrinks towards it).
    """
    # Zero-width intervals (the padding pieces of curves with fewer pieces than others in
    # the batch) get no parts: their knot survives as the next interval's start, and knots
    # piled on one value would only cost work and memory.
    real = knots[..., 1:] > knots[..., :-1]
    intervals = real.sum(-1, keepdim=True)
    if total is None:
        need = parts_needed(err, budget, order) * real
        needed = need.sum(-1, keepdim=True)
        K = float(min(needed.max().item(), max_size))
        share = need * (K / needed)
        parts = share.floor().clamp_min(1.0) * real
        K = int(parts.sum(-1).max().item())
    else:
        # One part each, the rest in proportion to err^(1/order): the parts' errors then come
        # out about equal. A curve with no measurable error anywhere (a straight line) gets
        # its parts in proportion to the intervals' widths.
        K = int(total)
        weight = err.clamp_min(0.0) ** (1.0 / order) * real
        width = (knots[..., 1:] - knots[..., :-1]) * real
        flat = weight.sum(-1, keepdim=True) <= 0
        weight = torch.where(flat, width, weight)
        weight = weight / weight.sum(-1, keepdim=True).clamp_min(torch.finfo(err.dtype).tiny)
        share = real + weight * (K - intervals)
        parts = share.floor().clamp_min(1.0) * real
    spare = K - parts.sum(-1, keepdim=True)                                    # >= 0
    # Spare parts go to the real intervals shortchanged most by the rounding (the largest
    # remainders: a part more where the error is largest matters, its error falls as h^4).
    shortfall = torch.where(real, parts - share, torch.inf)
    order = torch.argsort(shortfall, dim=-1)
    rank = torch.empty_like(order).scatter_(
        -1, order, torch.arange(order.shape[-1], device=order.device).expand_as(order))
    extra = torch.div(spare, intervals, rounding_mode="floor") + (
        rank < torch.remainder(spare, intervals))
    parts = (parts + extra * real).long()
    return _split(knots, parts, torch.cumsum(parts, -1), K, graded)


def _split(knots: Tensor, parts: Tensor, ends: Tensor, K: int,
           graded: Tensor | None = None) -> Tensor:
    """Knots ``(*batch, K + 1)`` splitting interval ``i`` into ``parts_i`` equal parts
    (``ends``: the inclusive running sums of ``parts``, the last ``K``, or less in a row that
    then ends in copies of its last knot)."""
    j = torch.arange(K, device=knots.device).expand(*parts.shape[:-1], K)
    i = torch.searchsorted(ends, j.contiguous(), right=True).clamp_max(parts.shape[-1] - 1)
    first = torch.gather(ends - parts, -1, i)
    lo = torch.gather(knots[..., :-1], -1, i)
    hi = torch.gather(knots[..., 1:], -1, i)
    q = (j - first).to(knots.dtype)
    n = torch.gather(parts, -1, i).to(knots.dtype)
    frac = q / n if graded is None else cut_fraction(q, n, torch.gather(graded, -1, i))
    inner = torch.where(j < ends[..., -1:], lo + (hi - lo) * frac, knots[..., -1:])
    return torch.cat([inner, knots[..., -1:]], -1)
