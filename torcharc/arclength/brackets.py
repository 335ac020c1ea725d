"""Which table interval holds each query: ``searchsorted``, or a merge for uniform targets.

The general case is one binary search per query in its curve's row of knots. The common
constant-speed case — the same evenly spaced fractions ``u = linspace(0, 1, N)`` (or
distances, or a slice of such a grid) for every curve — is a merge of two sorted lists
instead: each *knot* finds its place among the evenly spaced queries by arithmetic,
corrected against the actual queries so rounding cannot misplace it; a histogram of those
places, summed cumulatively, gives every query its interval. That is exact (the same
integers ``searchsorted`` returns) and replaces a binary search per query by a running
sum, two to four times faster on CPU.
"""

from __future__ import annotations

import torch

Tensor = torch.Tensor

# Below this many queries the plain search is as fast and simpler.
_MERGE_MIN_QUERIES = 1 << 14
# Rounding can misplace a knot's first guess by a query; each round checks every knot and
# moves the misplaced ones by one, and knots still misplaced after the last round send the
# whole call to the plain search.
_ROUNDS = 3


def bracket(inner: Tensor, x: Tensor, guide: Tensor | None = None,
            scale: Tensor | None = None) -> Tensor:
    """``searchsorted(inner, x, right=True)`` per row: the number of knots ``<= x``.

    Args:
        inner: sorted interior knots ``(*batch, K)``.
        x: queries ``(*batch, N)``.
        guide: optional shared sorted targets ``(N,)`` with ``x ≈ guide · scale`` per row
            (``x`` must then be sorted along its last axis); enables the merge.
        scale: ``(*batch,)`` factors of ``guide`` (default 1).

    Returns:
        long indices ``(*batch, N)`` in ``[0, K]``.
    """
    x = x.detach()
    K, N = inner.shape[-1], x.shape[-1]
    if guide is None or x.numel() < _MERGE_MIN_QUERIES or K == 0 or N == 0:
        return torch.searchsorted(inner, x.contiguous(), right=True)
    # q_k: the first query >= knot k (queries before it lie below the knot). Targets from
    # linspace (the usual case) give it by arithmetic; a binary search costs as much as
    # the plain search saves.
    guide = guide.detach()
    lo_g, hi_g = guide[0], guide[-1]
    # Evenly spaced to within a quarter of a step (linspace, or a slice of one, up to
    # rounding): the first guess is then off by at most one query.
    even = torch.linspace(lo_g, hi_g, N, dtype=guide.dtype, device=guide.device)
    if not bool(hi_g > lo_g) or not bool(
            (guide - even).abs().max() <= 0.25 * (hi_g - lo_g) / (N - 1)):
        return torch.searchsorted(inner, x.contiguous(), right=True)
    per_row = ((N - 1) / (hi_g - lo_g)) / (1.0 if scale is None else scale.detach().unsqueeze(-1))
    offset = lo_g if scale is None else lo_g * scale.detach().unsqueeze(-1)
    q = ((inner - offset) * per_row).ceil_().clamp_(0, N).long()
    lo = torch.full((*x.shape[:-1], 1), -torch.inf, dtype=x.dtype, device=x.device)
    padded = torch.cat([lo, x, lo.neg()], -1)               # x[q - 1] at q, x[q] at q + 1
    for _ in range(_ROUNDS):
        too_far = torch.gather(padded, -1, q) >= inner      # the query before is not below
        too_near = torch.gather(padded, -1, q + 1) < inner  # the query at q is below
        if not bool((too_far | too_near).any()):
            break
        q = q - too_far.long() + too_near.long()
    else:
        return torch.searchsorted(inner, x.contiguous(), right=True)
    hist = torch.zeros(*x.shape[:-1], N + 1, dtype=torch.long, device=x.device)
    hist.scatter_add_(-1, q, torch.ones_like(q))
    return hist[..., :N].cumsum(-1)
