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
          negative integral), each interval on one piece of the curve.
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
    v = speed_at_intervals(curve, lo, hi, x)                   # (*batch, I, n)
    return torch.matmul(v, w) * (hi - lo)                      # a weighted sum over the nodes


def inside(lo: Tensor, hi: Tensor) -> Tensor:
    """A few units in the last place left of ``hi`` (not below ``lo``): a point on the
    interval's own piece, where the curve gives the speed at the interval's right end."""
    point = hi
    for _ in range(4):
        point = torch.nextafter(point, lo)
    return torch.maximum(point, lo)


def speed_at_intervals(curve, lo: Tensor, hi: Tensor, y: Tensor) -> Tensor:
    """Speeds at ``lo + (hi - lo)·y`` of every interval, seen from inside it: ``y = 1``
    gives the speed of the interval's own piece at ``hi`` (at a joint the speed may jump).

    Each interval must lie on one piece of the curve (between two consecutive breakpoints,
    either end included), as every table and quadrature interval does.

    Shapes: ``lo``, ``hi`` ``(*batch, I)`` (batch as the curve's), ``y`` ``(n,)`` in
    ``[0, 1]``; returns ``(*batch, I, n)``.
    """
    v = curve._interval_velocity(lo, hi, y)
    if v is None:
        nodes = lo.unsqueeze(-1) + (hi - lo).unsqueeze(-1) * y
        nodes = torch.where(y == 1, inside(lo, hi).unsqueeze(-1), nodes)
        lead, (count, n) = nodes.shape[:-2], nodes.shape[-2:]
        v = curve.velocity(nodes.reshape(*lead, count * n))
        v = v.reshape(*v.shape[:-2], count, n, v.shape[-1]).movedim(-1, 0)
    return safe_norm(v, dim=0)


def polynomial_speeds(q: Tensor, y: Tensor) -> Tensor:
    """Speeds ``(*rest, n)`` of the velocities ``q`` ``(D, *rest, r)`` (power form, lowest
    first) at the shared local parameters ``y`` ``(n,)``: one matrix product with their
    powers, then the norm over the coordinates."""
    powers = torch.stack([y ** k for k in range(q.shape[-1])])
    return safe_norm(torch.matmul(q, powers), dim=0)


# Below this share of real (positive-width) intervals a batch's speeds are sampled on its
# real intervals alone (`speed_at_real_intervals`).
PACKED_BELOW = 0.85


def speed_at_real_intervals(curve, lo: Tensor, hi: Tensor, y: Tensor) -> Tensor:
    """`speed_at_intervals` where the free slots (zero-width intervals, which a batch's
    narrower curves end in) are not sampled: their speeds are 0. Where the curve gives the
    velocity of intervals on rows of its batch (`Curve._row_velocity_polynomial`) and under
    `PACKED_BELOW` of the intervals are real, only the real ones are evaluated, each on its
    own row (the same values as `speed_at_intervals` there); otherwise every interval, as
    `speed_at_intervals` does (free slots then keep their speeds).

    Shapes: ``lo``, ``hi`` ``(B, I)`` (the curve's batch ``(B,)``), ``y`` ``(n,)``;
    returns ``(B, I, n)``."""
    # (Under torch.compile nothing is read back: every slot is sampled.)
    if (lo.ndim != 2 or tuple(curve.batch_shape) != tuple(lo.shape[:1])
            or torch.compiler.is_compiling()):
        return speed_at_intervals(curve, lo, hi, y)
    real = (hi > lo).reshape(-1)
    index = torch.nonzero(real).squeeze(-1)
    if index.numel() >= PACKED_BELOW * real.numel():
        return speed_at_intervals(curve, lo, hi, y)
    rows = torch.div(index, lo.shape[-1], rounding_mode="floor")
    q = curve._row_velocity_polynomial(lo.reshape(-1)[index], hi.reshape(-1)[index], rows)
    if q is None:
        return speed_at_intervals(curve, lo, hi, y)
    v = polynomial_speeds(q, y)                                         # (R, n)
    out = v.new_zeros(real.numel(), y.numel()).index_copy(0, index, v)
    return out.view(*lo.shape, y.numel())
