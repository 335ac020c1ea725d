"""Inversion by safeguarded Newton iteration on ``s(t) - s* = 0`` (Eberly's hybrid).

Start from the table's estimate; bracket the root by the table's knots; each step uses
``s(t) = s(t_lo) + ∫_{t_lo}^{t} ‖P'‖`` (Gauss–Legendre) and ``s'(t) = ‖P'(t)‖``; a Newton step
that leaves the bracket, or meets zero speed, becomes a bisection step.
"""

from __future__ import annotations

import torch

from .._math import safe_norm
from ..arclength.gauss import interval_lengths
from .implicit import attach_implicit_gradient

Tensor = torch.Tensor


def newton_invert(curve, s: Tensor, table, iterations: int, nodes: int) -> Tensor:
    """``t`` with ``s(t) = s`` for absolute targets ``s`` ``(*batch, N)`` in ``[0, L]``."""
    with torch.no_grad():
        s_d = s.detach()
        knots_t, knots_s = table.t.detach(), table.s.detach()
        idx = torch.searchsorted(knots_s[..., 1:-1].contiguous(), s_d.contiguous(), right=True)
        lo = torch.gather(knots_t, -1, idx)
        hi = torch.gather(knots_t, -1, idx + 1)
        s_lo = torch.gather(knots_s, -1, idx)
        knot_t, knot_s_idx = lo, idx
        t = table.t_of_s(s_d).clamp(lo, hi)
        for _ in range(iterations):
            f = s_lo + interval_lengths(curve, lo, t, nodes) - s_d
            v = safe_norm(curve.velocity(t))
            # Tighten the bracket; keep s at its lower end so the integral stays local.
            below = f < 0
            s_lo = torch.where(below, f + s_d, s_lo)
            lo = torch.where(below, t, lo)
            hi = torch.where(f > 0, t, hi)
            step = f / torch.where(v > 0, v, torch.ones_like(v))
            newton = t - step
            ok = (v > 0) & (newton >= lo) & (newton <= hi)
            t = torch.where(ok, newton, 0.5 * (lo + hi))
        L = table.length.detach().unsqueeze(-1)
        t = torch.where(s_d >= L, torch.ones_like(t), t)
        t = torch.where(s_d <= 0, torch.zeros_like(t), t)
    knot_s = torch.gather(table.s, -1, knot_s_idx)
    floor = (1e-8 * table.length.detach().clamp_min(torch.finfo(t.dtype).tiny)).unsqueeze(-1)
    return attach_implicit_gradient(curve, t, s, knot_t, knot_s, nodes, floor)
