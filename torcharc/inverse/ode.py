"""Inversion by solving ``dt/ds = 1 / ‖P'(t)‖`` directly with torchdiffeq.

Two layouts (see [`torcharc.methods.ODE`][torcharc.methods.ODE]):

- ``"per_query"``: target ``q`` of curve ``b`` lies in piece ``j`` (found from the pieces'
  lengths, themselves an ODE solve); its own state runs ``dt/dτ = (s_q - S_j) / ‖P'(t)‖``
  from ``t = a_j`` over pseudo-time ``τ ∈ [0, 1]``. Any per-curve targets, never crossing a
  joint or cusp (solved in ``w = √τ``, which makes a start on a cusp regular); state and
  work ``O(B·N)`` per step, step count set by the hardest target.
- ``"shared"``: targets shared by the batch are sorted and one state per curve runs
  ``dt/ds = 1/‖P'(t)‖`` through all of them; state ``O(B)``, output by the solver's dense
  interpolation, but steps cross piece edges (the controller shrinks steps there).
"""

from __future__ import annotations

import torch
from torch import nn

from .._math import safe_norm
from .._odeint import solve
from ..arclength.ode import curve_tensors, ode_segment_lengths

Tensor = torch.Tensor


class _InverseSpeed(nn.Module):
    """``dt/dτ = Δ / max(‖P'(t)‖, floor)``, or in ``w = √τ``: ``dt/dw = 2w Δ / max(‖P'‖, floor)``.

    The ``w`` form is used per query, where every solve starts on a piece edge, which may be a
    cusp: there ``t - a ~ √τ`` has an infinite slope in ``τ`` but is linear in ``w``, so the
    solver meets no singularity (and away from cusps the substitution costs nothing).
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


def _attach(t: Tensor, x: Tensor, slope: Tensor) -> Tensor:
    """Add the gradient ``∂t/∂x = slope`` (values unchanged) for an input kept out of the solve."""
    if x.requires_grad and torch.is_grad_enabled():
        return t + (x - x.detach()) * slope
    return t


def _speed(curve, t: Tensor, floor: Tensor) -> Tensor:
    with torch.no_grad():
        return torch.maximum(safe_norm(curve.velocity(t)), floor)


def piece_lengths(curve, edges: Tensor, config) -> Tensor:
    lo, hi = edges[..., :-1], edges[..., 1:]
    return ode_segment_lengths(curve, lo, hi - lo, config.ode_options())


def ode_invert_per_query(curve, s: Tensor, edges: Tensor, lengths: Tensor, config) -> Tensor:
    """``t(s)`` for absolute targets ``(*batch, N)``; ``lengths``: the pieces, ``(*batch, P)``."""
    lo, hi = edges[..., :-1], edges[..., 1:]
    start_s = torch.cumsum(lengths, -1) - lengths
    j = torch.searchsorted(start_s[..., 1:].detach().contiguous(), s.detach().contiguous(),
                           right=True)
    a = torch.gather(lo, -1, j)
    b = torch.gather(hi, -1, j)
    width = (hi - lo).clamp_min(torch.finfo(s.dtype).tiny)
    mean_speed = (lengths / width).detach()
    floor = (config.speed_floor * torch.gather(mean_speed, -1, j)).clamp_min(
        torch.finfo(s.dtype).tiny)
    # Start each solve from the slower end of its piece: a cusp there is made regular by the
    # w = √τ time, while a cusp at the far end would make the solution's slope blow up.
    with torch.no_grad():
        inside_hi = torch.maximum(torch.nextafter(torch.nextafter(hi, lo), lo), lo)
        v_ends = safe_norm(curve.velocity(torch.cat([lo, inside_hi], -1)))
        pieces = lo.shape[-1]
        backward = torch.gather(v_ends[..., pieces:] < v_ends[..., :pieces], -1, j)
    start = torch.where(backward, b, a)
    delta = s - torch.where(backward, torch.gather(start_s + lengths, -1, j),
                            torch.gather(start_s, -1, j))
    # Δ carries the gradients of the targets and of the pieces' lengths; it stays out of the
    # solve (an adjoint solve would otherwise re-run the length solve inside every step of
    # its backward pass) and is attached by the implicit relation ∂t/∂Δ = 1/‖P'(t)‖.
    func = _InverseSpeed(curve, delta.detach(), floor, sqrt_time=True)
    grid = torch.tensor([0.0, 1.0], dtype=s.dtype, device=s.device)
    t = solve(func, start, grid, config.ode_options(), adjoint_params=curve_tensors(curve))[-1]
    t = torch.minimum(torch.maximum(t, a), b)
    return _attach(t, delta, 1 / _speed(curve, t, floor))


def ode_invert_shared(curve, s: Tensor, L: Tensor, normalized: bool, config) -> Tensor:
    """``t`` for 1-D targets ``(N,)`` shared by the batch: one state per curve.

    ``s`` are absolute distances (``dt/ds = 1/‖P'‖``) or, with ``normalized``, fractions
    ``u`` (``dt/du = L/‖P'‖``); ``L`` is ``(*batch,)``.
    """
    grid, inverse = torch.unique(s.detach(), sorted=True, return_inverse=True)
    zero = torch.zeros(1, dtype=s.dtype, device=s.device)
    has_zero = bool(grid[0] == 0)
    if not has_zero:
        grid = torch.cat([zero, grid])
        inverse = inverse + 1
    batch = curve.batch_shape
    floor = (config.speed_floor * L.detach()).clamp_min(torch.finfo(s.dtype).tiny)
    rate = L if normalized else torch.ones(batch, dtype=s.dtype, device=s.device)
    func = _InverseSpeed(curve, rate.detach(), floor)
    t0 = torch.zeros(batch, dtype=s.dtype, device=s.device)
    # Targets between steps come from the solver's dense interpolant (dopri8's: ~1e-8 of L);
    # solver_options={"step_t": targets} lands on each of them, at a cost of N steps or more.
    path = solve(func, t0, grid, config.ode_options(), adjoint_params=curve_tensors(curve))
    t = path.movedim(0, -1).index_select(-1, inverse)            # (*batch, N)
    # Gradients of the targets and of L by the implicit relation s(t) = rate·x:
    # ∂t/∂x = rate/‖P'(t)‖ and ∂t/∂rate = x/‖P'(t)‖.
    if torch.is_grad_enabled() and (s.requires_grad or rate.requires_grad):
        v = _speed(curve, t, floor.unsqueeze(-1))
        t = _attach(t, s, rate.detach().unsqueeze(-1) / v)
        t = _attach(t, rate.unsqueeze(-1), s.detach() / v)
    return t.clamp(0.0, 1.0)
