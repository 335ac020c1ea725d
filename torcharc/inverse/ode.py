"""Inversion by solving ``dt/ds = 1 / ‖P'(t)‖`` directly with torchdiffeq.

Two layouts (see :class:`torcharc.methods.ODE`):

- ``"per_query"``: target ``q`` of curve ``b`` lies in piece ``j`` (found from the pieces'
  lengths, themselves an ODE solve); its own state runs ``dt/dτ = (s_q - S_j) / ‖P'(t)‖``
  from ``t = a_j`` over pseudo-time ``τ ∈ [0, 1]``. Any per-curve targets, never crossing a
  joint or cusp; state and work ``O(B·N)`` per step, step count set by the hardest target.
- ``"shared"``: targets shared by the batch are sorted and one state per curve runs
  ``dt/ds = 1/‖P'(t)‖`` through all of them; state ``O(B)``, output by the solver's dense
  interpolation, but steps cross piece edges (the controller shrinks steps there).
"""

from __future__ import annotations

import torch
from torch import nn

from .._math import safe_norm
from .._odeint import solve
from ..arclength.ode import ode_segment_lengths

Tensor = torch.Tensor


class _InverseSpeed(nn.Module):
    """``dt/dτ = Δ / max(‖P'(t)‖, floor)``."""

    def __init__(self, curve, delta: Tensor, floor: Tensor) -> None:
        super().__init__()
        self.curve, self.delta, self.floor = curve, delta, floor

    def forward(self, tau: Tensor, t: Tensor) -> Tensor:
        if t.ndim == len(self.curve.batch_shape):       # one state per curve: (*batch,)
            v = safe_norm(self.curve.velocity(t.unsqueeze(-1))).squeeze(-1)
        else:
            v = safe_norm(self.curve.velocity(t))
        return self.delta / torch.maximum(v, self.floor)


def _params(curve, *extra):
    return tuple(p for p in curve.parameters() if p.requires_grad) + tuple(
        e for e in extra if e.requires_grad)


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
    delta = s - torch.gather(start_s, -1, j)
    width = (hi - lo).clamp_min(torch.finfo(s.dtype).tiny)
    mean_speed = (lengths / width).detach()
    floor = (config.speed_floor * torch.gather(mean_speed, -1, j)).clamp_min(
        torch.finfo(s.dtype).tiny)
    func = _InverseSpeed(curve, delta, floor)
    grid = torch.tensor([0.0, 1.0], dtype=s.dtype, device=s.device)
    t = solve(func, a, grid, config.ode_options(), adjoint_params=_params(curve, delta))[-1]
    return torch.minimum(torch.maximum(t, a), b)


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
    func = _InverseSpeed(curve, rate, floor)
    t0 = torch.zeros(batch, dtype=s.dtype, device=s.device)
    path = solve(func, t0, grid, config.ode_options(), adjoint_params=_params(curve, rate))
    t = path.movedim(0, -1).index_select(-1, inverse)            # (*batch, N)
    # Gradient with respect to the targets themselves: dt/ds = 1/‖P'(t)‖.
    if s.requires_grad and torch.is_grad_enabled():
        with torch.no_grad():
            v = torch.maximum(safe_norm(curve.velocity(t)), floor.unsqueeze(-1))
        t = t + (s - s.detach()) * rate.detach().unsqueeze(-1) / v
    return t.clamp(0.0, 1.0)
