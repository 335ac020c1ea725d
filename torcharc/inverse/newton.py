"""Inversion by safeguarded Newton iteration on ``s(t) - s* = 0`` (Eberly's hybrid).

Start from the table's estimate; bracket the root by the table's knots; each step uses
``s(t)`` from the adaptive quadrature behind the table (the lengths before ``t``'s interval
plus a Gauss–Legendre integral inside it, exact to rounding) and ``s'(t) = ‖P'(t)‖``; a
Newton step that leaves the bracket, or meets zero speed, becomes a bisection step.
"""

from __future__ import annotations

import torch

from .._math import blocks, safe_norm
from ..arclength.pieces import piece_edges
from ..arclength.quadrature import adaptive_intervals
from .implicit import attach_implicit_gradient

Tensor = torch.Tensor


def newton_invert(curve, s: Tensor, table, iterations: int) -> Tensor:
    """``t`` with ``s(t) = s`` for absolute targets ``s`` ``(*batch, N)`` in ``[0, L]``."""
    quadrature = table.quadrature
    if quadrature is None:                      # a chord table: measure the curve properly
        quadrature = adaptive_intervals(curve, piece_edges(curve), nodes=4)
    L = quadrature.length.sum(-1).detach().unsqueeze(-1)
    with torch.no_grad():
        s_d = s.detach()
        # Each query evaluates 2n + 1 velocities per iteration; large batches go in blocks.
        count = s_d.shape[-1]
        rows = s_d.numel() // max(1, count)
        step = blocks(count, rows, (2 * quadrature.nodes + 1) * (curve.dim + 2)
                      * s_d.element_size())
        t = torch.cat([_solve(curve, quadrature, table, L, part, iterations)
                       for part in s_d.split(step, -1)], -1)
    floor = (1e-8 * L).clamp_min(torch.finfo(t.dtype).tiny)
    return attach_implicit_gradient(curve, t, s, lambda x: quadrature.s_at(curve, x), floor)


def _solve(curve, quadrature, table, L: Tensor, s_d: Tensor, iterations: int) -> Tensor:
    """The detached Newton–bisection solve for targets ``s_d`` ``(*batch, M)``."""
    knots_t, knots_s = table.t, table.s.detach()
    idx = table.locate(s_d)
    lo = torch.gather(knots_t, -1, idx)
    hi = torch.gather(knots_t, -1, idx + 1)
    s_lo = torch.gather(knots_s, -1, idx)
    s_hi = torch.gather(knots_s, -1, idx + 1)
    # The table's Hermite estimate on the interval just found: the start, ~tol·L from t*.
    t = table.t_in_interval(idx, s_d).clamp(lo, hi)
    for _ in range(iterations):
        f = quadrature.s_at(curve, t) - s_d
        v = safe_norm(curve.velocity(t))
        lo = torch.where(f < 0, t, lo)
        hi = torch.where(f > 0, t, hi)
        step = f / torch.where(v > 0, v, torch.ones_like(v))
        newton = t - step
        ok = (v > 0) & (newton >= lo) & (newton <= hi)
        t = torch.where(ok, newton, 0.5 * (lo + hi))
    # A target on a knot (to rounding) is that knot: at a cusp, where ‖P'‖ = 0, Newton
    # would only creep towards it.
    close = 4 * torch.finfo(t.dtype).eps * L
    t = torch.where((s_d - s_lo).abs() <= close, torch.gather(knots_t, -1, idx), t)
    t = torch.where((s_hi - s_d).abs() <= close, torch.gather(knots_t, -1, idx + 1), t)
    t = torch.where(s_d >= L, torch.ones_like(t), t)
    return torch.where(s_d <= 0, torch.zeros_like(t), t)
