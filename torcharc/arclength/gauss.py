"""Gauss–Legendre rules applied to batches of intervals.

All integrals in torcharc are of the speed ``‖P'(t)‖`` over parameter intervals that lie
inside one smooth piece of the curve, where Gauss–Legendre converges geometrically.
"""

from __future__ import annotations

import numpy as np
import torch

from .._math import blocks, safe_norm

Tensor = torch.Tensor


def _legendre(n: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Nodes and weights on ``[0, 1]`` as Python floats (float64), computed once per ``n``."""
    rule = _RULES.get(n)
    if rule is None:
        x, w = np.polynomial.legendre.leggauss(n)
        # Map from [-1, 1] to [0, 1] once, in float64.
        rule = _RULES[n] = (tuple(((x + 1.0) / 2.0).tolist()), tuple((w / 2.0).tolist()))
    return rule


# The rules torcharc uses are made at import: inside torch.compile they are then constants,
# with no call into NumPy to trace.
_RULES: dict[int, tuple[tuple[float, ...], tuple[float, ...]]] = {}
for _n in (1, 2, 3, 4, 5, 6, 7, 8, 10, 12, 16, 24, 32):
    _legendre(_n)


def gauss_legendre(n: int, dtype: torch.dtype, device: torch.device) -> tuple[Tensor, Tensor]:
    """Nodes and weights of the ``n``-point Gauss–Legendre rule on ``[0, 1]``, each ``(n,)``."""
    x, w = _legendre(int(n))
    return (torch.tensor(x, dtype=dtype, device=device),
            torch.tensor(w, dtype=dtype, device=device))


def interval_lengths(curve, lo: Tensor, hi: Tensor, n: int) -> Tensor:
    """``∫_lo^hi ‖P'(t)‖ dt`` with the ``n``-point rule, per interval.

    Shape:
        - ``lo``, ``hi``: ``(*batch, I)`` interval ends (any order; ``hi < lo`` gives a
          negative integral).
        - returns: ``(*batch, I)``.
    """
    x, w = gauss_legendre(n, lo.dtype, lo.device)
    lo, hi = torch.broadcast_tensors(lo, hi)
    count = lo.shape[-1]
    rows = lo.numel() // max(1, count)
    step = blocks(count, rows, n * (curve.dim + 2) * lo.element_size())
    if step >= count:
        return _rule(curve, lo, hi, x, w)
    return torch.cat([_rule(curve, a, b, x, w)
                      for a, b in zip(lo.split(step, -1), hi.split(step, -1), strict=True)], -1)


def _rule(curve, lo: Tensor, hi: Tensor, x: Tensor, w: Tensor) -> Tensor:
    h = hi - lo
    nodes = lo.unsqueeze(-1) + h.unsqueeze(-1) * x          # (*batch, I, n)
    v = speed_at_intervals(curve, nodes)
    return torch.matmul(v, w) * h                              # a weighted sum over the nodes


def speed_at_intervals(curve, nodes: Tensor) -> Tensor:
    """Speeds at ``nodes`` of shape ``(*batch, I, n)`` (batch as the curve's), same shape."""
    lead = nodes.shape[:-2]
    v = safe_norm(curve.velocity(nodes.reshape(*lead, nodes.shape[-2] * nodes.shape[-1])))
    return v.reshape(*v.shape[:-1], *nodes.shape[-2:])
