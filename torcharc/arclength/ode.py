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

import math

import torch
from torch import nn

from .._math import safe_norm
from .._odeint import DenseSolution, ODEOptions, curve_name, integrate, solve
from .gauss import interval_lengths
from .quadrature import adaptive_intervals, lost, resolution

Tensor = torch.Tensor


def resolution_step(a: Tensor, b: Tensor) -> Tensor:
    """The pseudo-time step (``t = a + σ (b - a)``) below which ``t`` moves by fewer than 16
    of its floating-point spacings: the finest step an error test can use on ``[a, b]``."""
    ulp = torch.nextafter(torch.maximum(a.abs(), b.abs()), torch.full_like(a, math.inf))
    ulp = ulp - torch.maximum(a.abs(), b.abs())
    width = (b - a).abs()
    return torch.where(width > 0, 16 * ulp / torch.where(width > 0, width, 1.0), 1.0).to(
        torch.float64)


def strictly_inside(a: Tensor, b: Tensor) -> tuple[Tensor, Tensor]:
    """The first and last floating-point numbers strictly inside ``[a, b]`` (``a`` for a
    segment too narrow to have any), in their own dtype.

    A right-hand side evaluated at a breakpoint may see the neighbouring piece (a joint
    belongs to the piece on its right, and a rounded breakpoint can fall on either side).
    A speed that jumps at the very end of a step is a discontinuity no step size resolves:
    the step is rejected until it underflows. Evaluating one unit in the last place inside
    keeps every solve on its own piece's polynomial.
    """
    lo, hi = torch.nextafter(a, b), torch.nextafter(b, a)
    narrow = lo > hi
    return torch.where(narrow, a, lo), torch.where(narrow, a, hi)


class _SpeedAlongSegments(nn.Module):
    """``d/dσ y = (b - a) ‖P'(a + σ (b - a))‖ / scale`` for a set of parameter segments,
    evaluated strictly inside each (see `strictly_inside`)."""

    def __init__(self, curve, start: Tensor, width: Tensor, scale: Tensor) -> None:
        super().__init__()
        self.curve = curve
        self.start, self.width, self.scale = start, width, scale
        self.lo, self.hi = strictly_inside(start, start + width)

    def forward(self, sigma: Tensor, y: Tensor) -> Tensor:
        return self.rate(sigma.unsqueeze(-1)).squeeze(-1)

    def rate(self, sigma: Tensor) -> Tensor:
        """The right-hand side at pseudo-times ``(*batch, M, n)`` (``n`` per segment), in one
        evaluation of the curve."""
        t = self.start.unsqueeze(-1) + sigma * self.width.unsqueeze(-1)
        t = torch.minimum(torch.maximum(t, self.lo.unsqueeze(-1)), self.hi.unsqueeze(-1))
        lead, (m, n) = t.shape[:-2], t.shape[-2:]
        v = safe_norm(self.curve.velocity(t.reshape(*lead, m * n))).reshape(t.shape)
        return v * (self.width / self.scale).unsqueeze(-1)


def rounding(curve, edges: Tensor) -> tuple[Tensor, Tensor]:
    """The curve's resolution and whether it is lost in rounding, both ``(*batch, 1)``.

    The resolution is [resolution][torcharc.arclength.quadrature.resolution]
    (``½·eps·max|P|``, the distance its coordinates resolve); a curve is lost when its
    first measurement (16-point Gauss–Legendre per piece, as the quadrature's) is
    [lost][torcharc.arclength.quadrature.lost]: its speeds are noise, and the quadrature
    and the table keep their first measurement of it.
    """
    with torch.no_grad():
        res = resolution(curve, edges)
        lo, hi = edges[..., :-1], edges[..., 1:]
        first = interval_lengths(curve, lo, hi, 16).sum(-1, keepdim=True)
        return res, lost(first, res)


#: The floors of a segment's steps add up to this fraction of the curve's resolution (plus
#: the rounding of its length): a whole resolution, spread over the steps, leaves a float32
#: curve's dense output a few resolutions off where its coordinates are ~100 times its
#: length; a sixteenth starts to cost steps on pieces whose speed is noise.
_RESOLUTION_SHARE = 4


def noise_floor(curve, res: Tensor, width: Tensor, vmax: Tensor) -> Tensor:
    """The speed error that rounding leaves in ``‖P'‖`` on segments of ``width``:
    ``eps·vmax`` (the speed's own rounding, ``vmax`` its largest sampled value) plus
    ``res / (4·width)`` (moving the coordinates by a quarter of their resolution across the
    segment). Integrated over a segment it is a length error of ``eps·vmax·width + res/4``:
    below the rounding of the length and of the coordinates.

    Shape: ``res`` ``(*batch, 1)``, ``width`` and ``vmax`` ``(*batch, M)``; returns
    ``(*batch, M)``."""
    eps = torch.finfo(curve.dtype).eps
    return eps * vmax + res / (_RESOLUTION_SHARE * width.clamp_min(torch.finfo(width.dtype).tiny))


def segment_scale(curve, start: Tensor, width: Tensor) -> tuple[Tensor, Tensor]:
    """A rough length of each segment (5-point average speed × width), never 0, and the
    largest of the 5 speeds."""
    with torch.no_grad():
        frac = torch.tensor([0.1, 0.3, 0.5, 0.7, 0.9], dtype=start.dtype, device=start.device)
        t = (start.unsqueeze(-1) + width.unsqueeze(-1) * frac)
        flat = t.reshape(*t.shape[:-2], t.shape[-2] * t.shape[-1])
        v = safe_norm(curve.velocity(flat)).reshape(t.shape)
        est = v.mean(-1) * width
        return torch.where(est > 0, est, torch.ones_like(est)), v.amax(-1)


def curve_tensors(curve) -> tuple[Tensor, ...]:
    """Every tensor of the curve that requires grad: what an adjoint solve must see.

    Buffers count too: a curve built from a network's output (``Bezier(net(x))``) holds its
    control points as a buffer that requires grad. Tensors a user function merely closes
    over cannot be found; register them on a module to have adjoint gradients reach them.
    """
    found = [p for p in curve.parameters() if p.requires_grad]
    found += [b for b in curve.buffers() if b.requires_grad]
    return tuple(found)


def _label(pieces: int):
    def label(idx: tuple[int, ...]) -> str:
        which = curve_name(idx[:-1])
        k = idx[-1]
        return f"{which}, piece {k}" if k < pieces else f"{which}, query {k - pieces}"
    return label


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
    1)`` (see `rounding`). Each step's error test then has an absolute floor of the length
    error rounding leaves over the step (`noise_floor` times its share of the segment, so
    the floors of a segment's steps add up to ``eps·vmax·width + res/4``): speeds that are
    rounding noise, near a zero of the speed or on a segment only a few resolutions long,
    cost a few steps instead of the step budget. A lost curve's steps all pass.
    """
    if opts.resolved_backend == "torcharc":
        sol, scale = ode_segment_solution(curve, start, width, opts, pieces, rounded)
        return sol.y1 * scale
    start = start.detach()
    scale, _ = segment_scale(curve, start, width.detach())
    func = _SpeedAlongSegments(curve, start, width.detach(), scale)
    y0 = torch.zeros_like(start)
    grid = torch.tensor([0.0, 1.0], dtype=start.dtype, device=start.device)
    y1 = solve(func, y0, grid, opts, adjoint_params=curve_tensors(curve))[-1] * scale
    if width.requires_grad and torch.is_grad_enabled():
        with torch.no_grad():
            v_end = safe_norm(curve.velocity(start + width))
        y1 = y1 + (width - width.detach()) * v_end
    return y1


def ode_segment_solution(curve, start: Tensor, width: Tensor, opts: ODEOptions,
                         pieces: int | None = None,
                         rounded: tuple[Tensor, Tensor] | None = None, *,
                         dense: bool = False) -> tuple[DenseSolution, Tensor]:
    """The ``"torcharc"`` solve of `ode_segment_lengths`, without gradient: its solution
    (``dense``: with every step's interpolant of ``s`` along the segment) in state units,
    and the units, ``(*batch, M)``; ``s`` along segment ``m`` is ``scale_m · y_m(σ)`` at
    ``t = start_m + σ·width_m``."""
    start, width = start.detach(), width.detach()
    scale, vmax = segment_scale(curve, start, width)
    func = _SpeedAlongSegments(curve, start, width, scale)
    label = _label(start.shape[-1] if pieces is None else pieces)
    floor = None
    if rounded is not None:
        res, gone = rounded
        # Per unit of pseudo-time (σ ∈ [0, 1] spans the segment), in state units.
        per_step = torch.where(gone, math.inf, noise_floor(curve, res, width, vmax)
                               * width / scale).to(torch.float64)

        def floor(tau, h, k, dy):
            return h * per_step

    sol = integrate(None, torch.zeros_like(start), opts, dense=dense, label=label,
                    min_step=resolution_step(start, start + width), floor=floor,
                    rate=func.rate)
    return sol, scale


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
        func = _SpeedAlongSegments(curve, lo, width, scale)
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
    `rounding`, computed when not given)."""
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
        piece_start = torch.cumsum(piece_len, -1) - piece_len
        out = torch.gather(piece_start, -1, j) + partial
    if grad:
        # The solve ran without autograd: attach the derivative of the exact s(t; θ) (and
        # ∂s/∂t = ‖P'(t)‖) from the differentiable quadrature, values unchanged.
        quad = adaptive_intervals(curve, edges)
        q = quad.length.sum(-1) if t is None else quad.s_at(curve, t)
        out = out + (q - q.detach())
    return out
