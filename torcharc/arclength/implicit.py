"""The gradient of a ``"gauss"`` table's lookup ``t(u)``, by the implicit function theorem.

A lookup finds ``t`` with ``s(t; θ) = u·L(θ)`` (``s`` the table's series, ``θ`` the curve's
parameters) without autograd; the gradient is attached afterwards. Written as two Newton
steps from ``t`` in differentiable operations (the speed in them held at its value,
`newton_expression`), ``t`` carries exact first and second derivatives, but every lookup
then gathers each interval's series coefficients with gradients and evaluates the series
twice through autograd: at a million queries that was half the lookup's time, and more in
the backward pass.

`ImplicitLookup` computes the first derivative directly instead:
``dt = -(ds(t) - d(u·L))·(2 - s'/v)/v``, the first derivative of those two steps, where
``ds(t) = ds_k + Δt·Σ_j dc_j·T_j(z)``: its backward pass scatters ``-w``, ``-w·Δt·T_j(z)``
(the Chebyshev values made on the fly, one at a time) and ``w·L``, ``w·u`` onto ``s``, the
series, ``u`` and ``L``. A backward pass that builds a graph of its own
(``create_graph=True``: Hessians, gradient penalties) differentiates the two Newton steps
instead, so second derivatives stay exact. Under ``torch.compile`` and inside torch.func's
transforms the steps are taken as they are; the scatters are out of place, so a vectorised
Jacobian (the backward pass under vmap) works too.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from . import interpolant as gauss_series

Tensor = torch.Tensor


def columns_at(cols: Tensor, k: Tensor, column_of_slot: Tensor | None) -> list[Tensor]:
    """Each row of a ``"gauss"`` table's ``series`` or ``lookup_columns`` ``cols`` at
    intervals ``k`` ``(*batch, N)``: from the slots' own columns ``(C, *batch, I)``, or
    through the slots' index ``column_of_slot`` into the real intervals' ``(C, R)``."""
    if column_of_slot is None:
        return gauss_series.gathered(cols, k)
    at = torch.gather(column_of_slot, -1, k)
    flat = at.reshape(-1)
    if at.numel() * cols.shape[0] <= gauss_series.ONE_GATHER:
        return list(cols.index_select(1, flat).view(-1, *at.shape).unbind(0))
    # (One row at a time; index_select on a row is 3-4x faster than torch.take.)
    return [c.index_select(0, flat).view(at.shape) for c in cols.unbind(0)]


@dataclass
class Lookup:
    """What a lookup found, all ``(*batch, N)`` and without gradient: the intervals ``k``,
    their starts ``t0``, widths ``dt`` and ``1/dt`` (0 on empty ones), ``t`` itself, the
    held speed ``v`` (floored) and the series' own ``slope`` there, and which queries
    carry a gradient (``live``: inside a non-empty interval of a curve with a length)."""

    k: Tensor
    t0: Tensor
    dt: Tensor
    inv_dt: Tensor
    t: Tensor
    v: Tensor
    slope: Tensor
    live: Tensor
    column_of_slot: Tensor | None


def newton_expression(found: Lookup, u: Tensor, length: Tensor, s: Tensor,
                      series: Tensor) -> Tensor:
    """``t`` plus two differentiable Newton steps on ``s(t) = u·L`` (their change held at
    0 in value): exact first and second derivatives in ``u``, ``length``, ``s`` and the
    ``series``."""
    t, dt, t0, inv_dt = found.t, found.dt, found.t0, found.inv_dt
    s0 = torch.gather(s, -1, found.k)
    coef = columns_at(series, found.k, found.column_of_slot)
    target = u * length.unsqueeze(-1)

    def s_at(x):
        return s0 + dt * gauss_series.clenshaw(coef, 2 * ((x - t0) * inv_dt) - 1)

    t1 = t - (s_at(t) - target) / found.v
    t2 = t1 - (s_at(t1) - target) / found.v
    change = torch.where(found.live, t2 - t, torch.zeros_like(t))
    return t + (change - change.detach())


class ImplicitLookup(torch.autograd.Function):
    """``t`` (its value unchanged) with the gradient of `newton_expression`, computed
    directly in a plain backward pass (see the module). Every tensor comes in as an
    argument (`attach` unpacks a `Lookup`), so that torch.func's transforms see them."""

    @staticmethod
    def forward(t, k, t0, dt, inv_dt, v, slope, live, column_of_slot, u, length, s, series):
        return t.clone()

    @staticmethod
    def setup_context(ctx, inputs, output):
        ctx.save_for_backward(*inputs)

    @staticmethod
    def backward(ctx, grad: Tensor):
        t, k, t0, dt, inv_dt, v, slope, live, column_of_slot, u, length, s, series = (
            ctx.saved_tensors)
        found = Lookup(k=k, t0=t0, dt=dt, inv_dt=inv_dt, t=t, v=v, slope=slope, live=live,
                       column_of_slot=column_of_slot)
        needs = ctx.needs_input_grad[-4:]
        none = (None,) * 9
        if torch.is_grad_enabled():
            # A backward pass with a graph of its own: the two steps' derivatives, exact to
            # the second order. Each input through an alias of its own: the length is a view
            # of s, and a gradient taken at s itself would count the path through the
            # length once more (autograd adds the length's own gradient to s again).
            with torch.enable_grad():
                alias = [x.view_as(x) for x in (u, length, s, series)]
                t_steps = newton_expression(found, *alias)
            inputs = [x for x, need in zip(alias, needs, strict=True) if need]
            got = iter(torch.autograd.grad(t_steps, inputs, grad, create_graph=True,
                                           allow_unused=True))
            return (*none, *(next(got) if need else None for need in needs))
        with torch.no_grad():
            # d t2 = -(ds(t) - d(u·L))·(2 - s'/v)/v: w is the factor of -(ds - d(u·L)).
            w = torch.where(live, grad * (2 - slope / v) / v, 0.0)
            grad_u = w * length.unsqueeze(-1) if needs[0] else None
            grad_length = (w * u).sum(-1) if needs[1] else None
            # (Out-of-place scatters throughout: a vectorised Jacobian runs this backward
            # under vmap, where an in-place scatter into a plain zero tensor cannot batch.)
            grad_s = torch.zeros_like(s).scatter_add(-1, k, -w) if needs[2] else None
            grad_series = _series_gradient(found, -w * dt, series) if needs[3] else None
        return (*none, grad_u, grad_length, grad_s, grad_series)


def attach(found: Lookup, u: Tensor, length: Tensor, s: Tensor, series: Tensor) -> Tensor:
    """``found.t`` carrying the gradient of `newton_expression`: the steps themselves under
    ``torch.compile`` and inside torch.func's transforms (``grad``, ``jacrev``, ``hessian``
    of them: their backward passes build graphs of their own under a transform, which
    `ImplicitLookup`'s would answer through ``torch.autograd.grad``), `ImplicitLookup`
    otherwise."""
    if torch.compiler.is_compiling() or _transformed():
        return newton_expression(found, u, length, s, series)
    return ImplicitLookup.apply(found.t, found.k, found.t0, found.dt, found.inv_dt, found.v,
                                found.slope, found.live, found.column_of_slot, u, length, s,
                                series)


def _transformed() -> bool:
    """Whether a torch.func transform (grad, vjp, jacrev, vmap, ...) is active."""
    return torch._C._functorch.maybe_current_level() is not None


def _series_gradient(found: Lookup, weight: Tensor, series: Tensor) -> Tensor:
    """``Σ_queries weight·T_j(z)`` onto each query's interval of every row ``j`` of
    ``series`` (its shape), the Chebyshev values made one row at a time."""
    z = 2 * ((found.t - found.t0) * found.inv_dt) - 1
    row = torch.zeros_like(series[0])
    if found.column_of_slot is None:
        def onto(values):
            return row.scatter_add(-1, found.k, values)
    else:
        at = torch.gather(found.column_of_slot, -1, found.k).reshape(-1)

        def onto(values):
            return row.index_add(0, at, values.reshape(-1))
    rows = [onto(weight)]
    if series.shape[0] > 1:
        rows.append(onto(weight * z))
    before, current = torch.ones_like(z), z
    two_z = 2 * z
    for _ in range(2, series.shape[0]):
        before, current = current, torch.addcmul(-before, two_z, current)
        rows.append(onto(weight * current))
    return torch.stack(rows)
