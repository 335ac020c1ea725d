"""Gradients of an inversion by the implicit-function theorem, to second order.

If ``t*`` solves ``F(t*; θ) = s(t*; θ) - s* = 0``, then ``∂t*/∂s* = 1/‖P'(t*)‖`` and
``∂t*/∂θ = -(∂s(t*; θ)/∂θ) / ‖P'(t*)‖``. The solve itself runs on detached values; here the
result is re-attached through one differentiable evaluation of the residual, so the
backward pass costs one local integral instead of unrolling the iterations.

The attached expression is itself differentiable, so double backward (Hessians,
Hessian-vector products, gradient penalties) gives the implicit function's second
derivatives too. With ``r = s* - s(t*; θ)`` (zero in value, not in its derivatives),
``v = ‖P'(t*; θ)‖`` and ``v_t = ∂v/∂t = P'·P''/v`` at the detached ``t*``,

``t = t* + q - (v_t / 2v) q²``, ``q = r / v``,

has ``t' = r'/v`` and ``t'' = r''/v - 2 r' v'/v² - v_t r'²/v³``: the first and second
derivatives of ``t(θ, s*)`` from differentiating ``F(t(θ), θ) = 0`` twice (derivatives of
third and higher order are not those of the implicit function).
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from .._math import safe_norm

Tensor = torch.Tensor


class _Attach(torch.autograd.Function):
    """``t* + q - b·q²`` with ``q = (r - detach(r)) / v``: ``t*`` in value, whatever ``r``.

    Inputs ``t*`` (detached), the residual ``r``, the speed ``v`` and ``b = v_t / 2v``
    (detached). A first-order backward is one division, ``grad/v`` for ``r``: ``q`` is 0,
    so the gradient in ``v`` (``-q/v`` times it) is exactly 0 and the speed's graph is not
    visited. A differentiable backward (``create_graph=True``) writes the same gradients
    with autograd ops of ``r`` and ``v``, so that their derivatives, the implicit function's
    second derivatives, follow.
    """

    generate_vmap_rule = True

    @staticmethod
    def forward(t_star: Tensor, r: Tensor, v: Tensor, bend: Tensor) -> Tensor:
        return t_star.clone()

    @staticmethod
    def setup_context(ctx, inputs, output) -> None:
        _, r, v, bend = inputs
        ctx.save_for_backward(r, v, bend)

    @staticmethod
    def backward(ctx, grad: Tensor):
        r, v, bend = ctx.saved_tensors
        if not torch.is_grad_enabled():
            return None, grad / v, None, None
        q = (r - r.detach()) / v
        grad_r = grad * (1 - 2 * bend * q) / v
        grad_v = -(grad_r * q) if ctx.needs_input_grad[2] else None
        return None, grad_r, grad_v, None


def attach_implicit_gradient(curve, t_star: Tensor, s_target: Tensor,
                             s_of_t: Callable[[Tensor], Tensor], speed_floor: Tensor) -> Tensor:
    """Return ``t_star`` (same values) carrying the implicit function's first and second
    derivatives in the curve's tensors and in ``s_target``.

    Args:
        curve: the curve.
        t_star: detached solution ``(*batch, N)``.
        s_target: the targets ``s*`` ``(*batch, N)`` (may require grad).
        s_of_t: differentiable ``t -> s(t; θ)`` (the same relation the solve satisfied).
        speed_floor: lower bound for ``‖P'(t*)‖`` ``(*batch, 1)`` (cusps give finite slopes;
            where the speed is below it, the speed's own derivatives are not taken).

    Returns:
        ``t`` ``(*batch, N)``, equal to ``t_star``; the module docstring gives the
            expression attached.
    """
    if not torch.is_grad_enabled():
        return t_star
    s_theta = s_of_t(t_star)
    if not (s_theta.requires_grad or s_target.requires_grad):
        return t_star
    _, d1, d2 = curve.derivatives(t_star, 2)
    with torch.no_grad():
        floor = speed_floor.expand(d1.shape[:-1])
        speed = safe_norm(d1.detach())
        slow = speed <= floor
        # v_t / 2v, the curvature of t(s) at t*: finite (the speed is at least the floor),
        # and 0 where the floor holds (there v is a constant).
        v = torch.maximum(speed, floor)
        bend = ((d1 / v.unsqueeze(-1)) * d2).sum(-1) / (2 * v)
        bend = bend.masked_fill_(slow | ~torch.isfinite(bend), 0.0)
    v = torch.where(slow, floor, safe_norm(d1)) if d1.requires_grad else v
    return _Attach.apply(t_star, s_target - s_theta, v, bend)
