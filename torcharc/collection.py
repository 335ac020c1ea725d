"""Points spread evenly over a whole collection of curves: one spacing for all of them.

``sample_collection(curves, n)`` shares ``n`` points among the curves of a batch by their
lengths, so a long contour gets many points and a short one few, at (nearly) the same
distance apart everywhere: 200 dots along the outlines of a word, say. A curve whose end
point is its start point (a closed contour) does not get a dot at its end on top of the
one at its start.
"""

from __future__ import annotations

import torch

from . import methods as M
from ._validation import check_positive_int
from .curves.base import Curve
from .entry import inverse, measure, prepare
from .reparam import PackedSamples

Tensor = torch.Tensor

__all__ = ["sample_collection"]


def sample_collection(curve: Curve, n: int, *, closed=None, method="table", table=None,
                      **options) -> PackedSamples:
    """``n`` points spread over all the curves of a batch at one spacing, packed.

    The curves share ``h = (Σ_b L_b) / (number of intervals)``: curve ``b`` gets ``k_b``
    intervals, ``k_b ≈ L_b / h`` (largest remainders, so the counts add up exactly), and
    its points at ``s = j · L_b / k_b``. An open curve gets ``k_b + 1`` points, its two
    ends included; a closed one ``k_b`` (its end point, which repeats its start, is
    dropped), so the closing gap is a spacing like the others. Every curve gets at least
    one interval. Spacings then differ between curves only by the rounding of ``k_b``
    (at most a factor ``1 ± 1/k_b`` from ``h``), and within a curve by the inversion's
    accuracy.

    Curves are taken in the order of the batch (row-major for several batch dimensions);
    a ragged batch ([`RaggedCurve`][torcharc.RaggedCurve]) and a single curve (one curve
    of the collection) work too.

    Args:
        curve: any [`Curve`][torcharc.Curve], usually a batch (a font's contours, an SVG's
            subpaths).
        n: the total number of points, at least the number of curves plus the number of
            open ones.
        closed: which curves are closed: ``None`` (default) for each curve whose end point
            is its start point (to ``1024·eps`` of its length and position, ``eps`` of
            float32 for half curves; curves built ``closed=True`` always), or a bool for
            all, or a sequence or tensor of ``(*batch,)`` bools.
        method, table, **options: the inversion, as [`invert`][torcharc.invert].

    Returns:
        [`PackedSamples`][torcharc.PackedSamples] ``(points, t, offsets)``: curve ``b``'s
            points are rows ``offsets[b]:offsets[b + 1]``, ``n`` rows in all.

    Raises:
        TypeError: ``curve`` is not a Curve; ``n`` is not an int.
        ValueError: ``n`` is below the minimum above; ``closed`` has the wrong shape; an
            empty batch.

    Shape:
        - ``curve``: batch ``(*batch,)``, ``B`` curves (``B = 1`` without batch dimensions).
        - returns: ``points`` ``(n, D)``, ``t`` ``(n,)``, ``offsets`` ``(B + 1,)`` int64.

    Example:
        >>> import torch, torcharc
        >>> squares = torch.tensor([[0., 0], [1, 0], [1, 1], [0, 1], [0, 0]])
        >>> curves = torcharc.Polyline(torch.stack([squares, 2 * squares]))  # perimeters 4, 8
        >>> samples = torcharc.sample_collection(curves, 12)
        >>> samples.offsets.tolist()                               # 4 and 8 points
        [0, 4, 12]
    """
    # One preparation (the curve, precision, the method config, the table's check); the
    # lengths and the inversion then run on the prepared curve without checking it again.
    p = prepare(curve, method, M.INVERSION_METHODS, options, table)
    n = check_positive_int("n", n)
    batch = curve.batch_shape
    count = batch.numel()
    if count == 0:
        raise ValueError(f"curve is an empty batch (batch_shape {tuple(batch)}): no curves to "
                         f"spread n points over")
    # The counts need the lengths only to share n out: the quadrature's, whatever the method.
    with p.computing():
        lengths = measure(p.work, None, M.Quadrature())
    lengths = lengths.detach().reshape(count).to(torch.float64).cpu()
    loops = _closed_flags(curve, closed, lengths, batch).cpu()
    open_count = int((~loops).sum())
    if n < count + open_count:
        raise ValueError(f"n must be at least {count + open_count} for these {count} curves "
                         f"({open_count} open: one interval each, and an open curve has a "
                         f"point at each end), got {n}")
    k = _apportion(lengths, n - open_count)                                # (B,) int64
    counts = k + (~loops).long()
    offsets = torch.cat([counts.new_zeros(1), counts.cumsum(0)])
    owner = torch.repeat_interleave(torch.arange(count), counts)           # (n,)
    j = torch.arange(n) - offsets[owner]
    width = int(counts.max())
    u = torch.ones(count, width, dtype=torch.float64)
    u[owner, j] = j.double() / k[owner].double()
    # The fractions in the dtype the work runs in (float32 for a half curve), t in the curve's.
    u = u.to(dtype=p.work.dtype, device=curve.device).reshape(*batch, width)
    with p.computing():
        t = p.answer(inverse(p.work, u, p.config, normalized=True, table=table))
    points = curve(t).reshape(count, width, -1)
    keep = (torch.arange(width) < counts.unsqueeze(-1)).to(curve.device)
    return PackedSamples(points[keep], t.reshape(count, width)[keep],
                         offsets.to(curve.device))


def _closed_flags(curve: Curve, closed, lengths: Tensor, batch: torch.Size) -> Tensor:
    """``(B,)`` bools: which curves' end point repeats their start."""
    count = batch.numel()
    if closed is None:
        if curve.closed:
            return torch.ones(count, dtype=torch.bool)
        with torch.no_grad():
            ends = curve(torch.tensor([0.0, 1.0], dtype=curve.dtype, device=curve.device))
        ends = ends.detach().reshape(count, 2, -1).to(torch.float64).cpu()
        gap = (ends[:, 1] - ends[:, 0]).norm(dim=-1)
        scale = lengths + ends[:, 0].abs().amax(-1)
        eps = torch.finfo(torch.promote_types(curve.dtype, torch.float32)).eps
        return gap <= 1024 * eps * scale
    if isinstance(closed, bool):
        return torch.full((count,), closed, dtype=torch.bool)
    flags = torch.as_tensor(closed)
    if flags.dtype != torch.bool or flags.shape not in (batch, torch.Size([count])):
        raise ValueError(f"closed must be None, a bool or {tuple(batch)} bools (one per "
                         f"curve), got {closed!r}")
    return flags.reshape(count).cpu()


def _apportion(lengths: Tensor, intervals: int) -> Tensor:
    """``(B,)`` int64 counts ``k_b >= 1`` summing to ``intervals``, ``k_b ≈ intervals · L_b /
    Σ L``: the curves whose share is below one get one, the others share what is left in
    proportion to their lengths, with the spare ones to the largest remainders."""
    count = lengths.numel()
    fixed = torch.zeros(count, dtype=torch.bool)
    while True:                                     # a few rounds: each fixes more curves
        free = torch.where(fixed, 0.0, lengths)
        left = intervals - int(fixed.sum())
        total = float(free.sum())
        quota = (free * (left / total) if total > 0
                 else (~fixed).double() * (left / max(int((~fixed).sum()), 1)))
        short = ~fixed & (quota < 1)
        if not bool(short.any()):
            break
        fixed |= short
    quota = torch.where(fixed, 1.0, quota)
    k = quota.floor().clamp_min(1.0)
    spare = intervals - int(k.sum())
    order = torch.argsort(quota - k, descending=True, stable=True)
    k[order[:spare]] += 1
    return k.long()
