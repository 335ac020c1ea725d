"""Inversion by safeguarded Newton iteration on ``s(t) - s* = 0`` (Eberly's hybrid).

Start from the table's estimate; bracket the root by the table's knots; each step uses
``s(t)`` exact to rounding (the lengths before ``t``'s interval plus a Gauss–Legendre integral
inside it: the table's own intervals where they are fine enough, see
`ArcLengthTable.quadrature`, else an adaptive quadrature of the curve) and
``s'(t) = ‖P'(t)‖``; a Newton step that leaves the bracket, or meets zero speed, becomes a
bisection step.

Every query iterates until it has converged — its residual is within ``tol·L``, or one more
Newton step is predicted to bring it there, or its step or bracket is down to rounding —
and is then frozen; the batch iterates while any query has not, on the columns of queries
that have not, up to ``max_iterations``.
"""

from __future__ import annotations

import torch

from .._math import blocks, safe_norm
from ..arclength.brackets import bracket
from ..arclength.pieces import piece_edges
from ..arclength.quadrature import Intervals, adaptive_intervals, lost
from .implicit import attach_implicit_gradient

Tensor = torch.Tensor

# A Newton step from residual f lands at about ½|v'|(f/v)²: the query is done after it when
# that is below tol·L / _PREDICTION_MARGIN (no further evaluation).
_PREDICTION_MARGIN = 16


def default_newton_tol(dtype: torch.dtype) -> float:
    """Default relative residual ``|s(t) - s*| / L`` of Newton inversion, per dtype."""
    return 1e-15 if dtype == torch.float64 else 1e-7


def newton_measure(curve, table) -> tuple[Intervals, Tensor]:
    """The measure Newton iterates on: a quadrature exact to rounding and ``s(t_k)`` at the
    table's knots by that quadrature, ``(*batch, K)``.

    The table's own intervals serve where they are fine enough (see
    [`ArcLengthTable.quadrature`][torcharc.ArcLengthTable.quadrature]); beside a loose,
    fixed-size or chord table the curve is measured by adaptive quadrature, and the table's
    knots by the same measure, so that brackets and lengths agree with it.
    """
    quadrature = table.quadrature
    if quadrature is not None:
        return quadrature, table.s.detach()
    quadrature = adaptive_intervals(curve, piece_edges(curve), nodes=4)
    with torch.no_grad():
        knots_s = quadrature.s_at(curve, table.t)
        knots_s = torch.cat([torch.zeros_like(knots_s[..., :1]), knots_s[..., 1:]], -1)
    return quadrature, knots_s


def newton_invert(curve, s: Tensor, table, tol: float | None = None,
                  max_iterations: int = 50, measure=None) -> Tensor:
    """``t`` with ``s(t) = s`` for absolute targets ``s`` ``(*batch, N)`` in ``[0, L]``.

    Args:
        curve: the curve.
        s: targets ``(*batch, N)``.
        table: its [`ArcLengthTable`][torcharc.ArcLengthTable] (start, bracket).
        tol: relative residual to reach (default per dtype, see `default_newton_tol`).
        max_iterations: bound on the iterations; a query still unconverged then keeps its
            last iterate (inside its bracket, which every step keeps or shrinks).
        measure: `newton_measure` of the curve and table, if already made.

    A curve whose length is within 64 times the table's
    [`resolution`][torcharc.ArcLengthTable] (half an ulp of its coordinates) is lost in their
    rounding, and one whose squared speeds underflow (float32: shorter than ~4e-19) has
    speeds that are noise: either keeps the table's answer.
    """
    tol = default_newton_tol(s.dtype) if tol is None else float(tol)
    quadrature, knots_s = newton_measure(curve, table) if measure is None else measure
    L = quadrature.length.sum(-1).detach().unsqueeze(-1)
    with torch.no_grad():
        s_d = s.detach()
        # Each query evaluates 2n + 3 curve derivatives per iteration; large batches go in
        # blocks.
        count = s_d.shape[-1]
        rows = s_d.numel() // max(1, count)
        step = blocks(count, rows, (2 * quadrature.nodes + 3) * (curve.dim + 2)
                      * s_d.element_size())
        t = torch.cat([_solve(curve, quadrature, table, knots_s, L, part, tol, max_iterations)
                       for part in s_d.split(step, -1)], -1)
    floor = (1e-8 * L).clamp_min(torch.finfo(t.dtype).tiny)
    return attach_implicit_gradient(curve, t, s, lambda x: quadrature.s_at(curve, x), floor)


def _solve(curve, quadrature, table, knots_s: Tensor, L: Tensor, s_d: Tensor, tol: float,
           max_iterations: int) -> Tensor:
    """The detached Newton–bisection solve for targets ``s_d`` ``(*batch, M)``; ``knots_s``:
    ``s(t_k)`` by the ``quadrature``'s measure."""
    knots_t = table.t
    idx = bracket(knots_s[..., 1:-1].contiguous(), s_d)
    lo = torch.gather(knots_t, -1, idx)
    hi = torch.gather(knots_t, -1, idx + 1)
    s_lo = torch.gather(knots_s, -1, idx)
    s_hi = torch.gather(knots_s, -1, idx + 1)
    # The table's own estimate on the interval just found: the start, ~tol·L from t*.
    t = table.t_in_interval(idx, s_d).clamp(lo, hi)
    eps = torch.finfo(t.dtype).eps
    # Residuals below the table's resolution (half an ulp of the curve's size) are noise; a
    # curve only a few times longer than it is a point written with rounding noise, whose
    # speeds no iteration can trust: it keeps the table's (monotone) answer.
    resolution = table.resolution.unsqueeze(-1)
    budget = torch.maximum(tol * L, resolution)
    # A target on a knot (to rounding) is that knot: at a cusp, where ‖P'‖ = 0, Newton
    # would only creep towards it. So are the ends.
    close = 4 * eps * L
    on_lo, on_hi = (s_d - s_lo).abs() <= close, (s_hi - s_d).abs() <= close
    done = on_lo | on_hi | (s_d <= 0) | (s_d >= L) | lost(L, resolution)
    for _ in range(max_iterations):
        # Iterate on the columns where some curve's query has not converged.
        open_ = ~done
        while open_.ndim > 1:
            open_ = open_.any(0)
        cols = open_.nonzero().squeeze(-1)
        if cols.numel() == 0:
            break
        whole = cols.numel() == t.shape[-1]
        tc, loc, hic, sc, donec = ((x if whole else x.index_select(-1, cols))
                                   for x in (t, lo, hi, s_d, done))
        f = quadrature.s_at(curve, tc) - sc
        _, d1, d2 = curve.derivatives(tc, 2)
        v = safe_norm(d1)
        dv = (d1 * d2).sum(-1).abs() / torch.where(v > 0, v, torch.ones_like(v))
        fine = f.abs() <= budget
        loc = torch.where(f < 0, tc, loc)
        hic = torch.where(f > 0, tc, hic)
        step = f / torch.where(v > 0, v, torch.ones_like(v))
        newton = tc - step
        ok = (v > 0) & (newton >= loc) & (newton <= hic)
        new_t = torch.where(ok, newton, 0.5 * (loc + hic))
        # Done after this step: a Newton step predicted to land within the budget, a step
        # or bracket down to rounding. Done before it: a residual already within the budget.
        predicted = 0.5 * dv * step * step
        scale = torch.maximum(tc.abs(), torch.ones_like(tc)) * eps
        final = ok & (predicted * _PREDICTION_MARGIN <= budget)
        final |= ((new_t - tc).abs() <= 4 * scale) | (hic - loc <= 4 * scale)
        new_t = torch.where(fine | donec, tc, new_t)
        donec = donec | fine | final
        if whole:
            t, lo, hi, done = new_t, loc, hic, donec
        else:
            t = t.index_copy(-1, cols, new_t)
            lo = lo.index_copy(-1, cols, loc)
            hi = hi.index_copy(-1, cols, hic)
            done = done.index_copy(-1, cols, donec)
    t = torch.where(on_lo, torch.gather(knots_t, -1, idx), t)
    t = torch.where(on_hi, torch.gather(knots_t, -1, idx + 1), t)
    t = torch.where(s_d >= L, torch.ones_like(t), t)
    return torch.where(s_d <= 0, torch.zeros_like(t), t)
