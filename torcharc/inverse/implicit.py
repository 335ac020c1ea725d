"""Gradients of an inversion by the implicit-function theorem.

If ``t*`` solves ``s(t*; θ) = s*``, then ``∂t*/∂s* = 1/‖P'(t*)‖`` and
``∂t*/∂θ = -(∂s(t*; θ)/∂θ) / ‖P'(t*)‖``. The solve itself runs on detached values; here the
result is re-attached through one differentiable evaluation of the residual, so the
backward pass costs one local integral instead of unrolling the iterations.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from .._math import safe_norm

Tensor = torch.Tensor


def attach_implicit_gradient(curve, t_star: Tensor, s_target: Tensor,
                             s_of_t: Callable[[Tensor], Tensor], speed_floor: Tensor) -> Tensor:
    """Return ``t_star`` (same values) carrying the implicit-function-theorem gradient.

    Args:
        t_star: detached solution ``(*batch, N)``.
        s_target: the targets ``s*`` ``(*batch, N)`` (may require grad).
        s_of_t: differentiable ``t -> s(t; θ)`` (the same relation the solve satisfied).
        speed_floor: lower bound for ``‖P'(t*)‖`` ``(*batch, 1)`` (cusps give finite slopes).
    """
    if not torch.is_grad_enabled():
        return t_star
    s_theta = s_of_t(t_star)
    if not (s_theta.requires_grad or s_target.requires_grad):
        return t_star
    with torch.no_grad():
        v = safe_norm(curve.velocity(t_star))
        v = torch.maximum(v, speed_floor.expand_as(v))
    residual = s_target - s_theta
    return t_star + (residual - residual.detach()) / v
