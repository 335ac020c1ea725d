"""Inversion by solving ``dt/ds = 1 / ‖P'(t)‖`` as an ODE (see [ODE][torcharc.methods.ODE]).

The solve runs on detached values; gradients are attached afterwards by the
implicit-function theorem, ``∂t/∂s = 1/‖P'(t)‖`` and ``∂t/∂θ = -(∂s(t; θ)/∂θ)/‖P'(t)‖``,
with ``s(t; θ)`` from the differentiable adaptive Gauss–Legendre quadrature. So the gradient
is that of the exact inverse whatever the solver did (no error from stepping across a joint
or a kink, no memory for the solver's steps), and costs one quadrature of the curve.

Layouts with the ``"torcharc"`` backend (a step size per state element):

- ``"shared"`` (and ``"auto"``): one solve of ``ds/dσ = (b_j - a_j) ‖P'(t)‖`` along every
  smooth piece ``[a_j, b_j]`` of every curve (``t = a_j + σ (b_j - a_j)``; state ``B·P``
  elements, whatever ``N``), which gives the lengths and, from the solver's dense output,
  ``s`` along each step. Its right-hand side depends on ``σ`` alone, so a step's stages
  are one evaluation of the curve. Every target, shared ``(N,)`` or per curve
  ``(*batch, N)``, is found in the sorted step ends and solved for on its step's quartic
  (the inverse of the solution, exact up to the solve's own error in ``s``). The solver
  never steps across a joint; a cusp inside a piece costs a few rejected steps.
- ``"per_query"``: each target gets its own state, a solve of ``dt/ds = 1/‖P'‖`` from the
  nearer end of its piece over an arc length ``H`` in the time ``w ∈ [0, 1]`` with
  ``s = H w²`` (``dx/dw = 2 w H / (‖P'(t)‖ (b_j - a_j))``, ``t = a_j + x (b_j - a_j)``, or
  from ``b_j``), which makes a cusp at the piece's end regular (state ``B·N``; no
  interpolation).

Rounding noise (``"torcharc"``): each step's error test has an absolute floor, what the
rounding of the speed makes of the step (`_HalfRate.error_floor`; over a piece the floors
add up to a length below the rounding of its length and coordinates); the speed floor is at
least ``res / width`` (slower speeds cover less than the resolution ``res`` over the
piece); a piece no longer than ``res`` is crossed evenly; and a curve lost in rounding (see
[lost][torcharc.arclength.quadrature.lost]) answers ``t = u``, as one of length 0 does.

With the ``"torchdiffeq"`` backend (one step size for the whole state): ``"per_query"`` as
above but in ``dt/ds`` from the slower end of the piece; ``"shared"`` first solves the
pieces, stacked in one state, read at 16 equal spans of each, then each target from the
slower end of its span (a second call; short spans keep the one step size from being set
by the longest solve).
"""

from __future__ import annotations

import math

import torch
from torch import nn

from .._math import safe_norm
from .._ode_pieces import (
    STAGE_TIMES,
    noise_floor,
    ode_segment_solution,
    resolution_step,
    rounding,
    segment_scale,
    strictly_inside,
)
from .._odeint import curve_name, integrate, solve
from .._queries import expand_shared
from ..arclength.ode import ode_piece_lengths, ode_sub_lengths
from ..arclength.pieces import piece_edges
from ..arclength.quadrature import adaptive_intervals, lost
from .implicit import attach_implicit_gradient
from .targets import distances, zero_length

Tensor = torch.Tensor

GRIDS = ("auto", "shared", "per_query")
#: With grid="auto", targets use the shared layout from this many on: below it a state per
#: target costs little and needs no dense interpolant.
SHARED_GRID_MIN_TARGETS = 64
#: torchdiffeq's shared layout: each piece's solve is read at this many equal spans, and
#: each target is solved for from the slower end of its span.
SUB_SPANS = 16


class _HalfRate(nn.Module):
    """``dx/dw = 2 w H / (max(‖P'(t)‖, floor) · width)`` with ``t = start + sign · x · width``.

    Every argument has the state's shape ``(*batch, K)``: each element is an independent
    solve from ``start`` over an arc length ``H`` in the time ``w = √(s / H)``, on the piece
    ``[a, b]`` (``t`` is kept strictly inside it, on the piece's own polynomial). Where
    ``chord`` is set (a piece no longer than the curve's resolution, whose speeds are
    rounding noise) the speed is the piece's mean ``mean = length / width`` instead: ``t``
    moves evenly along it, ``dx/dw = 2 w H / length`` (``x = w²/2`` on a half piece).
    ``noise`` is the speed error rounding leaves on the piece
    (``_ode_pieces.noise_floor``), for `error_floor`.
    """

    def __init__(self, curve, start: Tensor, sign: Tensor, width: Tensor, dist: Tensor,
                 floor: Tensor, a: Tensor, b: Tensor, mean: Tensor, chord: Tensor,
                 noise: Tensor) -> None:
        super().__init__()
        self.curve, self.start, self.sign, self.width = curve, start, sign, width
        self.lo, self.hi = strictly_inside(a, b)
        positive = width > 0
        # 2 H / width, 0 on zero-width pieces (t stays at their start).
        self.gain = torch.where(positive, 2 * dist / torch.where(positive, width, 1.0), 0.0)
        self.floor = floor
        # The even rate 2 H / (width · mean) = 2 H / length on chord pieces (0 if H = 0).
        self.chord = chord
        self.even = torch.where(self.gain > 0, self.gain / torch.where(mean > 0, mean, 1.0),
                                0.0)
        # noise / gain: with k / w = gain / max(‖P'‖, floor) the floor of error_floor.
        self.moving = (self.gain > 0) & ~chord
        self.noise_per_gain = (noise / torch.where(self.moving, self.gain, 1.0)).to(
            torch.float64)

    def param(self, x: Tensor) -> Tensor:
        t = self.start + self.sign * x.clamp(0.0, 1.0) * self.width
        return torch.minimum(torch.maximum(t, self.lo), self.hi)

    def forward(self, w: Tensor, x: Tensor) -> Tensor:
        v = safe_norm(self.curve.velocity(self.param(x).to(self.curve.dtype))).to(x.dtype)
        return w * torch.where(self.chord, self.even, self.gain / torch.maximum(v, self.floor))

    def error_floor(self, tau: Tensor, h: Tensor, k: list[Tensor], dx: Tensor) -> Tensor:
        """The error in ``x`` not asked for on a step that moves it by ``dx``: what the
        rounding of the speed, ``noise``, makes of it, ``|dx| · noise / ‖P'‖`` with the
        largest speed of the step's stages (``inf`` on chord pieces and where there is
        nothing to go).

        In ``s`` that is ``|dx| · width · noise``, so the floors of a solve add up to at most
        ``width · noise = eps·vmax·width + res/4``: a length error below the rounding of the
        piece's length and of the curve's size. Near a zero of the speed, or on a piece a
        few resolutions long, the speed's rounding noise is large beside it and no step
        size resolves ``x`` to ``rtol``; there the floor lets the steps through.
        """
        rate = None
        for c, ki in zip(STAGE_TIMES, k, strict=True):
            w = tau + c * h
            r = torch.where(w > 0, ki / torch.where(w > 0, w, 1.0), math.inf)
            rate = r if rate is None else torch.minimum(rate, r)
        return torch.where(self.moving, dx.abs() * self.noise_per_gain * rate, math.inf)


class _InverseSpeed(nn.Module):
    """``dt/dτ = Δ / max(‖P'(t)‖, floor)``, or in ``w = √τ``: ``dt/dw = 2w Δ / max(‖P'‖, floor)``.

    The torchdiffeq layouts' right-hand side (one state per target, or per curve).
    """

    def __init__(self, curve, delta: Tensor, floor: Tensor, sqrt_time: bool = False) -> None:
        super().__init__()
        self.curve, self.delta, self.floor, self.sqrt_time = curve, delta, floor, sqrt_time

    def forward(self, tau: Tensor, t: Tensor) -> Tensor:
        if t.ndim == len(self.curve.batch_shape):       # one state per curve: (*batch,)
            v = safe_norm(self.curve.velocity(t.unsqueeze(-1))).squeeze(-1)
        else:
            v = safe_norm(self.curve.velocity(t))
        rate = self.delta / torch.maximum(v, self.floor)
        return 2 * tau * rate if self.sqrt_time else rate


def _label(curve, pieces: int | None):
    """Name a failing state element ``(*batch, k)`` by its curve (and piece)."""
    def label(idx: tuple[int, ...]) -> str:
        which = curve_name(idx[:-1])
        if pieces is None:
            return f"{which}, target {idx[-1]}"
        return f"{which}, piece {idx[-1] % pieces}"
    return label


def piece_lengths(curve, edges: Tensor, config,
                  rounded: tuple[Tensor, Tensor] | None = None) -> Tensor:
    """The lengths of the pieces ``(*batch, P)`` by one ODE solve (``rounded``: see
    ``_ode_pieces.rounding``)."""
    return ode_piece_lengths(curve, edges, config.ode_options(), rounded)


def _choose_grid(config, opts, count: int) -> str:
    grid = config.grid                      # checked by the config (methods.ODE)
    if grid != "auto":
        return grid
    if opts.resolved_backend == "torcharc":  # one solve of the pieces, whatever the targets
        return "shared"
    return "shared" if count > SHARED_GRID_MIN_TARGETS else "per_query"


def _needs_grad(curve, edges: Tensor, x: Tensor) -> bool:
    if not torch.is_grad_enabled():
        return False
    if x.requires_grad:
        return True
    return bool(curve.velocity(edges[..., :1]).requires_grad)


def ode_invert(curve, x: Tensor, shared: bool, normalized: bool, wrap: bool, config) -> Tensor:
    """``t(s)`` (or ``t(u)`` with ``normalized``) by ODE, gradients by the implicit function.

    Args:
        curve: the curve.
        x: targets, ``(N,)`` when ``shared`` else ``(*batch, N)``; distances or fractions.
        shared: whether ``x`` is shared by the batch.
        normalized: ``x`` are fractions ``u`` of each curve's length.
        wrap: closed curves take distances modulo their length.
        config: an [ODE][torcharc.methods.ODE] configuration.

    Returns:
        ``t`` ``(*batch, N)``.

    Raises:
        StepBudgetError: a solve used up ``max_steps`` (a ``RuntimeError``).
    """
    opts = config.ode_options()
    edges = piece_edges(curve)
    grid = _choose_grid(config, opts, x.shape[-1])
    grad = _needs_grad(curve, edges, x)
    xs = expand_shared(x, curve)
    own = opts.resolved_backend == "torcharc"
    with torch.no_grad():
        res, gone = rounding(curve, edges)                              # (*batch, 1)
        if own and grid == "shared":
            sol, scale = ode_segment_solution(curve, edges[..., :-1], edges.diff(dim=-1),
                                              opts, rounded=(res, gone), dense=True)
            lengths = sol.y1 * scale
        elif grid == "shared":
            sub_edges, sub_lengths = ode_sub_lengths(curve, edges, opts, SUB_SPANS)
            lengths = sub_lengths.unflatten(-1, (-1, SUB_SPANS)).sum(-1)
        else:
            lengths = piece_lengths(curve, edges, config, (res, gone) if own else None)
        L = lengths.sum(-1, keepdim=True)
        target = distances(xs.detach(), L, normalized, wrap and curve.closed)
        if own and grid == "shared":
            t = _invert_lengths(target, edges, lengths, sol, scale, res, gone)
        elif own:
            t = _own_invert(curve, target, edges, lengths, res, gone, config)
        elif grid == "shared":
            t = _torchdiffeq_per_query(curve, target, sub_edges, sub_lengths, config)
        else:
            t = _torchdiffeq_per_query(curve, target, edges, lengths, config)
        t = torch.where(target >= L, torch.ones_like(t), t)
        t = torch.where(target <= 0, torch.zeros_like(t), t)
        if own:
            t = _lost_in_rounding(t, xs.detach(), target, L, gone | lost(L, res), normalized)
    if grad:
        quad = adaptive_intervals(curve, edges)
        L_q = quad.length.sum(-1, keepdim=True)
        floor = (config.speed_floor * L_q.detach()).clamp_min(torch.finfo(t.dtype).tiny)
        target = distances(xs, L_q, normalized, wrap and curve.closed)
        t = attach_implicit_gradient(curve, t, target, lambda z: quad.s_at(curve, z), floor)
    return zero_length(t, xs.detach(), L, normalized)


def _lost_in_rounding(t: Tensor, x: Tensor, target: Tensor, L: Tensor, gone: Tensor,
                      normalized: bool) -> Tensor:
    """A curve lost in rounding (its speeds noise) answers ``t = u``: the fraction of its
    (rounding-level) length, which is what any of its points is."""
    if not bool(gone.any()):
        return t
    u = x.clamp(0.0, 1.0) if normalized else torch.where(
        L > 0, target / torch.where(L > 0, L, 1.0), 0.0).clamp(0.0, 1.0)
    return torch.where(gone, u, t)


def _invert_lengths(target: Tensor, edges: Tensor, lengths: Tensor, sol, scale: Tensor,
                    res: Tensor, gone: Tensor) -> Tensor:
    """The torcharc backend's shared layout: ``t`` where the solve of ``ds/dt`` along the
    pieces (its dense output) reaches each target.

    The ends of the solve's steps, in arc length from the curve's start, are one sorted
    sequence per curve ``(*batch, P·I)``: a search finds each target's step, and the step's
    quartic is solved for it (`DenseSolution.crossing`). A piece no longer than the
    resolution ``res``, and every piece of a curve lost in rounding (``gone``), is crossed
    evenly (``t`` linear in ``s``: its speeds are rounding noise)."""
    lo, width = edges[..., :-1], edges.diff(dim=-1)
    pieces = lo.shape[-1]
    start_s = torch.cumsum(lengths, -1) - lengths
    ends = sol.ends()                                              # (*batch, P, I)
    steps = ends.shape[-1]
    keys = (start_s.unsqueeze(-1) + scale.unsqueeze(-1) * ends.to(scale.dtype))
    keys = keys.flatten(-2).cummax(-1).values.contiguous()         # (*batch, P·I)
    pos = torch.searchsorted(keys, target.contiguous()).clamp_max(pieces * steps - 1)
    j = torch.div(pos, steps, rounding_mode="floor")
    rows = torch.arange(keys.numel() // keys.shape[-1], device=pos.device)
    flat = rows.reshape(*keys.shape[:-1], 1) * (pieces * steps) + pos
    local = target - torch.gather(start_s, -1, j)
    sigma = sol.crossing(local / torch.gather(scale, -1, j), flat)
    piece_len = torch.gather(lengths, -1, j)
    chord = torch.gather(lengths <= res, -1, j) | gone
    even = torch.where(piece_len > 0, local / torch.where(piece_len > 0, piece_len, 1.0), 0.0)
    sigma = torch.where(chord, even, sigma).clamp(0.0, 1.0)
    a, w = torch.gather(lo, -1, j), torch.gather(width, -1, j)
    return torch.minimum(a + sigma * w, a + w)


def _own_invert(curve, target: Tensor, edges: Tensor, lengths: Tensor, res: Tensor,
                gone: Tensor, config) -> Tensor:
    """The torcharc backend's per-query layout: one solve per target from the nearer end
    of its piece.

    Error control in ``x`` (the fraction of the piece's width) has an absolute floor of
    ``res / length``: an error in ``x`` moves ``s`` by about ``length`` times it, and errors
    in ``s`` below the curve's resolution ``res`` are not asked for. A piece no longer
    than ``res``, and every piece of a curve lost in rounding (``gone``, ``(*batch, 1)``), is
    crossed evenly (``t`` linear in ``s``, its speeds being rounding noise)."""
    lo, hi = edges[..., :-1], edges[..., 1:]
    start_s = torch.cumsum(lengths, -1) - lengths
    j = torch.searchsorted(start_s[..., 1:].contiguous(), target.contiguous(), right=True)
    width = hi - lo
    tiny = torch.finfo(target.dtype).tiny
    mean = lengths / width.clamp_min(tiny)
    # Speeds below res / width cover less than res over the whole piece: flooring them there
    # moves s by less than the resolution, and keeps rounding noise in the speed (which can
    # dip to 0 anywhere on a piece only a few resolutions long) from blowing up the rate.
    floor = torch.maximum(config.speed_floor * mean, res / width.clamp_min(tiny))
    floor = floor.clamp_min(tiny)
    chord = (lengths <= res) | gone
    noise = noise_floor(curve, res, width, segment_scale(curve, lo, width)[1])
    half = lengths / 2
    ahead = target - torch.gather(start_s, -1, j)
    behind = torch.gather(start_s + lengths, -1, j) - target
    forward = ahead <= torch.gather(half, -1, j)
    opts = config.ode_options()
    dist = torch.where(forward, ahead, behind).clamp_min(0.0)
    start = torch.where(forward, torch.gather(lo, -1, j), torch.gather(hi, -1, j))
    sign = torch.where(forward, 1.0, -1.0).to(target.dtype)
    func = _HalfRate(curve, start, sign, torch.gather(width, -1, j), dist,
                     torch.gather(floor, -1, j), torch.gather(lo, -1, j),
                     torch.gather(hi, -1, j), torch.gather(mean, -1, j),
                     torch.gather(chord, -1, j), torch.gather(noise, -1, j))
    x = integrate(func, torch.zeros_like(target), opts, label=_label(curve, None),
                  bounds=(0.0, 1.0), min_step=resolution_step(func.lo, func.hi),
                  floor=func.error_floor).y1
    a, b = torch.gather(lo, -1, j), torch.gather(hi, -1, j)
    wj = b - a
    t = torch.where(forward, a + x.clamp(0.0, 1.0) * wj, b - x.clamp(0.0, 1.0) * wj)
    return torch.minimum(torch.maximum(t, a), b)


def _torchdiffeq_per_query(curve, s: Tensor, edges: Tensor, lengths: Tensor,
                           config) -> Tensor:
    """torchdiffeq, one state per target ``(*batch, N)`` from the slower end of its piece."""
    lo, hi = edges[..., :-1], edges[..., 1:]
    start_s = torch.cumsum(lengths, -1) - lengths
    j = torch.searchsorted(start_s[..., 1:].contiguous(), s.contiguous(), right=True)
    a = torch.gather(lo, -1, j)
    b = torch.gather(hi, -1, j)
    width = (hi - lo).clamp_min(torch.finfo(s.dtype).tiny)
    mean_speed = lengths / width
    floor = (config.speed_floor * torch.gather(mean_speed, -1, j)).clamp_min(
        torch.finfo(s.dtype).tiny)
    # Start each solve from the slower end of its piece: a cusp there is made regular by the
    # w = √τ time, while a cusp at the far end would make the solution's slope blow up.
    inside_hi = torch.maximum(torch.nextafter(torch.nextafter(hi, lo), lo), lo)
    v_ends = safe_norm(curve.velocity(torch.cat([lo, inside_hi], -1)))
    pieces = lo.shape[-1]
    backward = torch.gather(v_ends[..., pieces:] < v_ends[..., :pieces], -1, j)
    start = torch.where(backward, b, a)
    delta = s - torch.where(backward, torch.gather(start_s + lengths, -1, j),
                            torch.gather(start_s, -1, j))
    func = _InverseSpeed(curve, delta, floor, sqrt_time=True)
    grid = torch.tensor([0.0, 1.0], dtype=s.dtype, device=s.device)
    t = solve(func, start, grid, config.ode_options())[-1]
    return torch.minimum(torch.maximum(t, a), b)
