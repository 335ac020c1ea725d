"""Gradients of an inversion by the implicit-function theorem.

If ``t*`` solves ``s(t*; θ) = s*``, then ``∂t*/∂s* = 1/‖P'(t*)‖`` and
``∂t*/∂θ = -(∂s(t*; θ)/∂θ) / ‖P'(t*)‖``. The solve itself runs on detached values; here the
result is re-attached through one differentiable evaluation of the residual, so the
backward pass costs one local integral instead of unrolling the iterations.
"""

from __future__ import annotations

import torch

from .._math import safe_norm
from ..arclength.gauss import interval_lengths

Tensor = torch.Tensor


def attach_implicit_gradient(curve, t_star: Tensor, s_target: Tensor, knot_t: Tensor,
                             knot_s: Tensor, nodes: int, speed_floor: Tensor) -> Tensor:
    """Return ``t_star`` (same values) carrying the implicit-function-theorem gradient.

    Args:
        t_star: detached solution ``(*batch, N)``.
        s_target: the targets ``s*`` ``(*batch, N)`` (may require grad).
        knot_t, knot_s: a knot below each solution and its arc length (``knot_s`` may carry
            the gradient of the table's integrals), each ``(*batch, N)``.
        nodes: Gauss–Legendre points of the local integral ``∫_{knot_t}^{t*} ‖P'‖``.
        speed_floor: lower bound for ``‖P'(t*)‖`` ``(*batch, 1)`` (cusps give finite slopes).
    """
    if not torch.is_grad_enabled():
        return t_star
    s_theta = knot_s + interval_lengths(curve, knot_t, t_star, nodes)
    if not (s_theta.requires_grad or s_target.requires_grad):
        return t_star
    with torch.no_grad():
        v = safe_norm(curve.velocity(t_star))
        v = torch.maximum(v, speed_floor.expand_as(v))
    residual = s_target - s_theta
    return t_star + (residual - residual.detach()) / v
