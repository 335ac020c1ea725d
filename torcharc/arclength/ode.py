"""Arc length by integrating ``ds/dt = ‖P'(t)‖`` as an ODE.

Every piece ``[a_j, b_j]`` of every curve is integrated at once, in its own pseudo-time
``σ ∈ [0, 1]`` (``t = a_j + σ (b_j - a_j)``), so the solver never steps across a joint or a
cusp. Queries ``s(t_q)`` get states of their own, integrated from the start of their piece.
States are divided by a rough size estimate so the tolerances act relatively for curves
of any scale.

With the ``"torcharc"`` backend every state element (piece or query) has its own step size,
an error test with an absolute floor at what rounding leaves in the speed (see
`ode_segment_lengths`), and the solve runs without autograd: the gradient is attached
afterwards from the differentiable adaptive Gauss–Legendre quadrature (the derivative of
the exact length, at the memory of one quadrature). With ``"torchdiffeq"`` it flows
through the solver (plain backprop, memory growing with the steps) or its adjoint
(``adjoint=True``).
"""

from __future__ import annotations

import torch

from .._math import safe_norm
from .._ode_pieces import SpeedAlongSegments, ode_segment_solution, rounding, segment_scale
from .._odeint import ODEOptions, solve
from .quadrature import adaptive_intervals

Tensor = torch.Tensor


def curve_tensors(curve) -> tuple[Tensor, ...]:
    """Every tensor of the curve that requires grad: what an adjoint solve must see.

    Buffers count too: a curve built from a network's output (``Bezier(net(x))``) holds its
    control points as a buffer that requires grad. Tensors a user function merely closes
    over cannot be found; register them on a module to have adjoint gradients reach them.
    """
    found = [p for p in curve.parameters() if p.requires_grad]
    found += [b for b in curve.buffers() if b.requires_grad]
    return tuple(found)


def ode_segment_lengths(curve, start: Tensor, width: Tensor, opts: ODEOptions,
                        pieces: int | None = None,
                        rounded: tuple[Tensor, Tensor] | None = None) -> Tensor:
    """``∫_{start}^{start+width} ‖P'‖ dt`` per segment by one ODE solve, ``(*batch, M)``.

    With ``"torcharc"`` the values carry no gradient (see
    [ode_arc_length][torcharc.arclength.ode.ode_arc_length]). With ``"torchdiffeq"``
    ``start`` carries no gradient; the gradient with respect to ``width`` (the queries' ``t``)
    is attached outside the solve as ``∂/∂width = ‖P'(start + width)‖``, so the adjoint
    solve needs only the curve's own tensors. ``pieces``: how many of the segments are
    whole pieces (for error messages).

    ``rounded`` (``"torcharc"``): the curve's resolution and whether it is lost, ``(*batch,
    1)`` (see ``rounding`` in ``torcharc._ode_pieces``). Each step's error test then has an
    absolute floor of the length error rounding leaves over the step (``noise_floor`` times
    its share of the segment, so the floors of a segment's steps add up to
    ``eps·vmax·width + res/4``): speeds that are rounding noise, near a zero of the speed or
    on a segment only a few resolutions long, cost a few steps instead of the step budget.
    A lost curve's steps all pass.
    """
    if opts.resolved_backend == "torcharc":
        sol, scale = ode_segment_solution(curve, start, width, opts, pieces, rounded)
        return sol.y1 * scale
    start = start.detach()
    scale, _ = segment_scale(curve, start, width.detach())
    func = SpeedAlongSegments(curve, start, width.detach(), scale)
    y0 = torch.zeros_like(start)
    grid = torch.tensor([0.0, 1.0], dtype=start.dtype, device=start.device)
    y1 = solve(func, y0, grid, opts, adjoint_params=curve_tensors(curve))[-1] * scale
    if width.requires_grad and torch.is_grad_enabled():
        # y1 + dw·v + ½dw²·v_t at the end (dw = 0 in value): ∂/∂width = ‖P'‖, and the
        # second derivatives ∂²/∂width² = v_t, ∂²/∂width∂θ = ∂‖P'‖/∂θ.
        _, d1, d2 = curve.derivatives(start + width.detach(), 2)
        v_end = safe_norm(d1)
        with torch.no_grad():
            v_t = (d1 * d2).sum(-1) / torch.where(v_end > 0, v_end, torch.ones_like(v_end))
        dw = width - width.detach()
        y1 = y1 + dw * (v_end + 0.5 * v_t * dw)
    return y1


def ode_sub_lengths(curve, edges: Tensor, opts: ODEOptions, parts: int
                    ) -> tuple[Tensor, Tensor]:
    """Every piece cut into ``parts`` equal parameter spans, and their lengths, by one solve
    of the pieces (no gradient): ``(*batch, P·parts + 1)`` edges and ``(*batch, P·parts)``
    lengths.

    With ``"torchdiffeq"`` the pieces are stacked in one state, each in its own pseudo-time,
    and the solution is read at the ``parts + 1`` span ends (steps land on them)."""
    with torch.no_grad():
        lo, width = edges[..., :-1].detach(), edges.diff(dim=-1).detach()
        frac = torch.linspace(0.0, 1.0, parts + 1, dtype=lo.dtype, device=lo.device)
        scale, _ = segment_scale(curve, lo, width)
        func = SpeedAlongSegments(curve, lo, width, scale)
        path = solve(func, torch.zeros_like(lo), frac, opts, land=True)  # (parts+1, *b, P)
        spans = (path.diff(dim=0) * scale).movedim(0, -1)                  # (*b, P, parts)
        nodes = lo.unsqueeze(-1) + width.unsqueeze(-1) * frac[:-1]
        sub = torch.cat([nodes.flatten(-2), edges[..., -1:].detach()], -1)
        return sub, spans.flatten(-2).clamp_min(0.0)


def _needs_grad(curve, edges: Tensor, t: Tensor | None) -> bool:
    if not torch.is_grad_enabled():
        return False
    if t is not None and t.requires_grad:
        return True
    return bool(curve.velocity(edges[..., :1].detach()).requires_grad)


def ode_piece_lengths(curve, edges: Tensor, opts: ODEOptions,
                      rounded: tuple[Tensor, Tensor] | None = None) -> Tensor:
    """The lengths of the curve's pieces ``(*batch, P)`` by one ODE solve (``rounded``: see
    ``_ode_pieces.rounding``, computed when not given)."""
    lo, hi = edges[..., :-1], edges[..., 1:]
    if rounded is None and opts.resolved_backend == "torcharc":
        rounded = rounding(curve, edges)
    y = ode_segment_lengths(curve, lo, hi - lo, opts, rounded=rounded)
    if opts.resolved_backend == "torcharc" and _needs_grad(curve, edges, None):
        quad = adaptive_intervals(curve, edges)
        q = quad.s_at(curve, hi) - quad.s_at(curve, lo)
        y = y + (q - q.detach())
    return y


def ode_arc_length(curve, edges: Tensor, t: Tensor | None, opts: ODEOptions):
    """Total length ``(*batch,)`` (``t=None``) or ``s(t)`` ``(*batch, N)`` by ODE."""
    lo, hi = edges[..., :-1], edges[..., 1:]
    pieces = lo.shape[-1]
    own = opts.resolved_backend == "torcharc"
    grad = own and _needs_grad(curve, edges, t)
    rounded = rounding(curve, edges) if own else None
    if t is None:
        out = ode_segment_lengths(curve, lo, hi - lo, opts, rounded=rounded).sum(-1)
    else:
        j = torch.searchsorted(edges[..., 1:-1].contiguous(), t.detach().contiguous(),
                               right=True)
        a = torch.gather(lo, -1, j)
        start = torch.cat([lo, a], -1)
        width = torch.cat([hi - lo, t - a], -1)
        y = ode_segment_lengths(curve, start, width, opts, pieces, rounded)
        piece_len, partial = y[..., :pieces], y[..., pieces:]
        # A query at its piece's end (t = 1 and every t clamped to it among them) takes the
        # piece's own length: the same value whatever else the solve holds (a solve of two
        # equal spans may differ in the last bit, by where each sits in a vector register).
        whole = torch.gather(piece_len, -1, j) + (partial - partial.detach())
        partial = torch.where(t >= torch.gather(hi, -1, j), whole, partial)
        piece_start = torch.cumsum(piece_len, -1) - piece_len
        out = torch.gather(piece_start, -1, j) + partial
    if grad:
        # The solve ran without autograd: attach the derivative of the exact s(t; θ) (and
        # ∂s/∂t = ‖P'(t)‖) from the differentiable quadrature, values unchanged.
        quad = adaptive_intervals(curve, edges)
        q = quad.length.sum(-1) if t is None else quad.s_at(curve, t)
        out = out + (q - q.detach())
    return out
