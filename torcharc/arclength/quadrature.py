"""Adaptive composite Gauss–Legendre quadrature of the speed, batched over curves.

Each interval is integrated with the ``n``- and ``2n``-point rules; their difference is an
(over-)estimate of the ``n``-point error and the ``2n``-point value is kept. Intervals are
refined by bisection, the same number per curve in each round (those with the largest
estimated errors), so a batch stays one rectangular tensor while every curve's intervals
go where *its* speed needs them.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import torch

from .gauss import interval_lengths
from .pieces import piece_grid
from .subdivide import subdivide

Tensor = torch.Tensor

DEFAULT_NODES = 8
MAX_ROUNDS = 40
# A curve no longer than this many times its resolution is a point written with rounding
# noise (or a float32 curve shrunk next to nothing far from the origin): its speeds are
# noise, which no refinement makes converge.
_LOST_RESOLUTIONS = 64


def resolution(curve, edges: Tensor) -> Tensor:
    """Half a unit in the last place of the curve's own size, ``½·eps·max|P - P(0)|`` over
    4 points per piece, ``(*batch, 1)``, detached: what rounding leaves of its lengths.

    The curve's size, not its coordinates': every family's velocity is made from
    differences of its data, or about its first data point (see
    `torcharc.PiecewiseBezier`), so a curve far from the world's origin (a survey in UTM
    metres, a level of a game) measures to its own rounding, not to 2e8's."""
    with torch.no_grad():
        pts = curve(piece_grid(edges, 4))
        scale = (pts - pts[..., :1, :]).abs().amax(-1).amax(-1, keepdim=True)
    return 0.5 * torch.finfo(scale.dtype).eps * scale


def lost(length: Tensor, res: Tensor) -> Tensor:
    """Where a length is lost in rounding, its speeds noise: within 64 resolutions (see
    `resolution`), or so short that
    ``‖P'‖² < 16·tiny`` underflows into the subnormals (float32: below ~4e-19). Such curves
    keep their first measurement. Shapes broadcast."""
    tiny = torch.finfo(length.dtype).tiny
    return (length.abs() <= _LOST_RESOLUTIONS * res) | (length.abs() < 4 * math.sqrt(tiny))


def default_max_intervals(pieces: int) -> int:
    """The default cap on quadrature intervals per curve, ``16384 + 64·pieces``: it grows
    with the number of pieces, so a long spline is measured as accurately as a short one."""
    return (1 << 14) + 64 * pieces


def default_tol(dtype: torch.dtype) -> float:
    """Default relative tolerance: near rounding level for the dtype."""
    return 1e-13 if dtype == torch.float64 else 1e-6


@dataclass
class Intervals:
    """Sorted, contiguous integration intervals per curve and their integrals.

    Shape: every field is ``(*batch, I)``; ``lo[..., 0] = 0`` and ``hi[..., -1] = 1``.
    """

    lo: Tensor
    hi: Tensor
    length: Tensor
    error: Tensor
    nodes: int = DEFAULT_NODES

    def s_at(self, curve, t: Tensor) -> Tensor:
        """``s(t)`` to the quadrature's accuracy: the lengths before ``t``'s interval plus a
        ``2n``-point integral inside it. ``t``: ``(*batch, N)``, returns the same shape."""
        # Accumulated in float64 so that float32 curves do not drift over many intervals.
        wide = self.length.to(torch.float64)
        before = (torch.cumsum(wide, -1) - wide).to(self.length.dtype)
        k = torch.searchsorted(self.lo[..., 1:].contiguous(), t.detach().contiguous(),
                               right=True)
        lo = torch.gather(self.lo, -1, k)
        return torch.gather(before, -1, k) + interval_lengths(curve, lo, t, 2 * self.nodes)


def _rule_pair(curve, lo: Tensor, hi: Tensor, n: int) -> tuple[Tensor, Tensor]:
    fine = interval_lengths(curve, lo, hi, 2 * n)
    coarse = interval_lengths(curve, lo.detach(), hi.detach(), n)
    return fine, (fine.detach() - coarse.detach()).abs()


def adaptive_intervals(curve, edges: Tensor, *, tol: float | None = None,
                       nodes: int = DEFAULT_NODES, max_intervals: int | None = None) -> Intervals:
    """Refine ``edges`` until the estimated error of every curve's length is ``<= tol·L``.

    Args:
        curve: the curve.
        edges: piece edges ``(*batch, P + 1)`` (see `piece_edges`).
        tol: relative tolerance on each curve's total length (default per dtype); the
            budget is ``tol·L`` plus the curve's
            `resolution`, and a curve
            `lost` in rounding is not refined.
        nodes: ``n`` of the ``n``/``2n`` Gauss–Legendre pair.
        max_intervals: cap on intervals per curve; reaching it warns (default
            `default_max_intervals` of the curve's number of pieces).
    """
    tol = default_tol(curve.dtype) if tol is None else float(tol)
    if max_intervals is None:
        max_intervals = default_max_intervals(edges.shape[-1] - 1)
    lo, hi = edges[..., :-1].detach(), edges[..., 1:].detach()
    floor = resolution(curve, edges)
    length, error = _rule_pair(curve, lo, hi, nodes)
    floor = torch.where(lost(length.detach().sum(-1, keepdim=True), floor),
                        torch.full_like(floor, torch.inf), floor)
    # One predicted layout first: the n-point rule's error falls as h^(2n), so the first
    # estimates say how many parts each piece needs (a few bisection rounds in one step);
    # the bisections below then fix whatever the prediction missed.
    total = length.detach().sum(-1, keepdim=True).abs()
    if lo.shape[-1] and not bool((error.sum(-1, keepdim=True) <= tol * total + floor).all()):
        share = (tol * total + floor) / lo.shape[-1]
        knots = subdivide(torch.cat([lo, hi[..., -1:]], -1), error, share, max_intervals,
                          order=2 * nodes)
        lo, hi = knots[..., :-1], knots[..., 1:]
        length, error = _rule_pair(curve, lo, hi, nodes)
    for _ in range(MAX_ROUNDS):
        total = length.detach().sum(-1, keepdim=True).abs()
        budget = tol * total + floor
        if bool((error.sum(-1, keepdim=True) <= budget).all()):
            break
        count = lo.shape[-1]
        if count >= max_intervals:
            worst = (error.sum(-1) / total.squeeze(-1).clamp_min(1e-300)).max().item()
            warnings.warn(f"arc-length quadrature stopped at {count} intervals per curve with "
                          f"estimated relative error {worst:.2e} > tol {tol:.1e}; raise "
                          f"max_intervals or loosen tol", RuntimeWarning, stacklevel=3)
            break
        # Bisect, per curve, as many intervals as the worst curve has above its share.
        share = budget / count
        k = int((error > share).sum(-1).max().item())
        k = max(1, min(k, count, max_intervals - count))
        _, pick = torch.topk(error, k, dim=-1)
        a = torch.gather(lo, -1, pick)
        b = torch.gather(hi, -1, pick)
        mid = 0.5 * (a + b)
        new_lo = torch.cat([a, mid], -1)
        new_hi = torch.cat([mid, b], -1)
        new_len, new_err = _rule_pair(curve, new_lo, new_hi, nodes)
        keep = torch.ones_like(lo, dtype=torch.bool).scatter(-1, pick, False)
        lo, hi, length, error = (
            _merge(old, keep, new, count - k)
            for old, new in ((lo, new_lo), (hi, new_hi), (length, new_len), (error, new_err))
        )
        # Sort by (lo, hi): a zero-width piece [a, a] must come before [a, b], or the
        # running sums of lengths would be assigned to the wrong interval.
        order = torch.argsort(hi, dim=-1, stable=True)
        order = torch.gather(order, -1, torch.argsort(torch.gather(lo, -1, order), dim=-1,
                                                      stable=True))
        lo, hi, length, error = (torch.gather(x, -1, order) for x in (lo, hi, length, error))
    return Intervals(lo, hi, length, error, nodes)


def _merge(old: Tensor, keep: Tensor, new: Tensor, kept: int) -> Tensor:
    """Concatenate, per curve, the kept entries of ``old`` (same count per curve) and ``new``."""
    kept_vals = old[keep].reshape(*old.shape[:-1], kept) if old.ndim > 1 else old[keep]
    return torch.cat([kept_vals, new], -1)
