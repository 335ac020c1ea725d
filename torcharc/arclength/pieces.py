"""Split a curve into smooth pieces: its breakpoints plus interior slow points (cusps).

Between pieces the speed may jump (segment joints) or have a kink (a cusp, where
``P'(t) = 0`` and ``‖P'‖`` behaves like ``|t - t0|``). Polynomial quadrature and
interpolation converge slowly across either, so every arc-length method works piece by piece.
"""

from __future__ import annotations

import torch

Tensor = torch.Tensor

# A piece is split at its slowest interior point when that speed is below this fraction of the
# piece's fastest sampled speed: cusps (speed 0) and sharp slow turns, where |P'| has a kink or
# nearly so. Above it the speed is smooth enough for Gauss–Legendre on the whole piece.
SLOW_FRACTION = 0.05
_SAMPLES = 16
_NEWTON_STEPS = 12
_SPLIT_ROUNDS = 3


def curve_breakpoints(curve) -> Tensor:
    """The curve's breakpoints expanded to ``(*batch, K + 1)``."""
    b = curve.breakpoints
    return b.expand(*curve.batch_shape, b.shape[-1]) if b.ndim == 1 else b


def piece_grid(edges: Tensor, per_piece: int) -> Tensor:
    """``per_piece`` equal steps in ``t`` inside every piece, every edge included.

    The one grid over a curve's pieces that tables, losses, frames, closest-point search and
    the command line all start from. ``edges`` may be shared ``(P + 1,)`` (the grid stays
    shared, which evaluates faster) or batched ``(*batch, P + 1)``.

    Shape:
        - ``edges``: ``(..., P + 1)``, sorted.
        - returns: ``(..., P·per_piece + 1)``, sorted, ``edges`` at every ``per_piece``-th entry.
    """
    lo, hi = edges[..., :-1], edges[..., 1:]
    frac = torch.arange(per_piece, dtype=edges.dtype, device=edges.device) / per_piece
    inner = (lo.unsqueeze(-1) + (hi - lo).unsqueeze(-1) * frac).flatten(-2)
    return torch.cat([inner, edges[..., -1:]], dim=-1)


@torch.no_grad()
def piece_edges(curve, split_slow: bool = True) -> Tensor:
    """Edges of the curve's smooth pieces, ``(*batch, P + 1)``, sorted, from 0 to 1.

    Starts from [`Curve.breakpoints`][torcharc.Curve.breakpoints]; with ``split_slow`` each piece
    is split at its interior speed minimum (located by safeguarded Newton on
    ``d/dt ‖P'‖² / 2 = P'·P'' = 0`` from the slowest local minimum of 16 samples) when that
    speed is below ``SLOW_FRACTION`` of the piece's fastest sample; the new pieces are searched
    again (a cubic can have two cusps). Curves of a batch
    that need no split get a zero-width piece instead, so every curve has the same count.
    Edges carry no gradient (they are positions of knots, not values).
    """
    edges = curve_breakpoints(curve).detach()
    if not split_slow or edges.numel() == 0:
        return edges
    # The pieces of a split are searched again: a cubic can reverse (have a cusp) twice.
    for _ in range(_SPLIT_ROUNDS):
        split = _slow_points(curve, edges)
        if split is None:
            break
        edges = torch.sort(torch.cat([edges, split], dim=-1), dim=-1).values
    return edges


def _slow_points(curve, edges: Tensor) -> Tensor | None:
    """One split point per piece ``(*batch, P)`` (a piece's start where it needs none), or
    ``None`` if no piece of the batch needs one."""
    lo, hi = edges[..., :-1], edges[..., 1:]
    frac = torch.linspace(0.0, 1.0, _SAMPLES + 2, dtype=edges.dtype, device=edges.device)
    grid = lo.unsqueeze(-1) + (hi - lo).unsqueeze(-1) * frac           # (*batch, P, S+2)
    lead = grid.shape[:-2]
    vel = curve.velocity(grid.reshape(*lead, grid.shape[-2] * grid.shape[-1]))
    speed = vel.norm(dim=-1).reshape(grid.shape)
    vmax = speed.amax(-1)
    # The slowest interior local minimum of the samples (a speed falling towards the piece's
    # end is no kink: the piece already ends there).
    interior = speed[..., 1:-1]
    local = (interior <= speed[..., :-2]) & (interior <= speed[..., 2:])
    vmin, i = torch.where(local, interior, torch.full_like(interior, torch.inf)).min(-1)
    # Only a minimum sampled below four times the threshold can hide one under it (a cusp
    # between samples leaves them ~6 % of the fastest): the others need no search.
    candidate = (vmin < 4 * SLOW_FRACTION * vmax) & (hi > lo)
    if not bool(candidate.any()):
        return None
    # Bracket the minimum between its neighbouring samples, then Newton with bisection.
    i = i + 1
    a = torch.gather(grid, -1, (i - 1).unsqueeze(-1)).squeeze(-1)
    b = torch.gather(grid, -1, (i + 1).unsqueeze(-1)).squeeze(-1)
    x = torch.gather(grid, -1, i.unsqueeze(-1)).squeeze(-1)
    for _ in range(_NEWTON_STEPS):
        _, d1, d2, d3 = curve.derivatives(x, 3)
        g = (d1 * d2).sum(-1)                                           # (1/2) d|P'|^2/dt
        dg = (d2 * d2).sum(-1) + (d1 * d3).sum(-1)
        a = torch.where(g < 0, x, a)
        b = torch.where(g > 0, x, b)
        step = torch.where(dg > 0, g / torch.where(dg > 0, dg, torch.ones_like(dg)),
                           torch.zeros_like(g))
        newton = x - step
        ok = (dg > 0) & (newton >= a) & (newton <= b)     # converged: newton == a or b
        x = torch.where(ok, newton, 0.5 * (a + b))
    # A cusp between two samples shows only after the search (the samples next to it can be
    # 6 % of the fastest): judge the minimum found. A minimum at the piece's end is no kink.
    v_x = curve.velocity(x).norm(dim=-1)
    margin = 1e-9 * (hi - lo)
    inside = (x - lo > margin) & (hi - x > margin)
    slow = (torch.minimum(vmin, v_x) < SLOW_FRACTION * vmax) & candidate & inside
    if not bool(slow.any()):
        return None
    return torch.where(slow, x, lo)
