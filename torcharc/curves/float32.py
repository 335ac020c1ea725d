"""The float32 view of a float16/bfloat16 curve, and the two seams that use it.

See ``torcharc._precision`` for the rules: a half curve stores its tensors as given; its
evaluation ([`Curve`][torcharc.Curve]'s position, velocity and derivatives, through
``evaluate``) and the arc-length entry points (through the preparation step,
``torcharc.entry.prepare``) compute on a ``Float32View`` and round the results to its
dtype.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import nn

from .._precision import COMPUTE_DTYPE, HALF_DTYPES, cast, compute_dtype, no_autocast
from .base import Curve

Tensor = torch.Tensor


class _Call(nn.Module):
    """Holds a curve so that `torch.func.functional_call` can swap its tensors for a call."""

    def __init__(self, curve: Curve) -> None:
        super().__init__()
        self.curve = curve

    def forward(self, fn: Callable, *args):
        return fn(self.curve, *args)


def _half_tensors(module: nn.Module) -> dict[str, Tensor]:
    """Every half parameter and buffer of ``module``, cast to float32 (differentiably)."""
    named = (*module.named_parameters(), *module.named_buffers())
    return {name: x.to(COMPUTE_DTYPE) for name, x in named
            if x is not None and x.dtype in HALF_DTYPES}


class Float32View(Curve):
    """A half-precision curve as a float32 curve: the arc-length machinery's view of it.

    Each call casts the base curve's float16/bfloat16 parameters and buffers to float32
    (for that call only, with their autograd history, so gradients flow back to the half
    tensors) and runs the family's own evaluation on them, with autocast disabled. The
    base curve is referenced, not registered: the view owns no tensors.

    Get it with ``float32_view``; a table (or an ``ArcLengthCurve``) built on a view holds
    it, and answers for the curve through it (``float32_view(curve, reuse=table.curve)``
    gives that view back). The swap is per call and in place on the
    base module (as `torch.func.functional_call` does): one curve must not be evaluated from
    two threads at once.
    """

    def __init__(self, base: Curve) -> None:
        super().__init__()
        object.__setattr__(self, "base", base)
        object.__setattr__(self, "_call", _Call(base))

    def run(self, fn: Callable, *args):
        """``fn(base, *args)`` with the base's half tensors swapped for float32 copies."""
        with no_autocast(self.base.device):
            tensors = _half_tensors(self._call)
            if not tensors:
                return fn(self.base, *args)
            return torch.func.functional_call(self._call, tensors, (fn, *args))

    @property
    def batch_shape(self) -> torch.Size:
        return self.base.batch_shape

    @property
    def dim(self) -> int:
        return self.base.dim

    @property
    def dtype(self) -> torch.dtype:
        return compute_dtype(self.base.dtype)

    @property
    def device(self) -> torch.device:
        return self.base.device

    @property
    def closed(self) -> bool:
        return self.base.closed

    @property
    def breakpoints(self) -> Tensor:
        return self.run(lambda c: c.breakpoints).to(self.dtype)

    def _derivatives(self, t: Tensor, order: int) -> list[Tensor]:
        out = self.run(lambda c, x: c._derivatives(x, order), t)
        return [d.to(self.dtype) for d in out]

    def _derivative(self, t: Tensor, k: int) -> Tensor:
        return self.run(lambda c, x: c._derivative(x, k), t).to(self.dtype)

    def _interval_velocity(self, lo: Tensor, hi: Tensor, y: Tensor) -> Tensor | None:
        out = self.run(lambda c, *args: c._interval_velocity(*args), lo, hi, y)
        return None if out is None else out.to(self.dtype)

    def _velocity_polynomial(self, lo: Tensor, hi: Tensor) -> Tensor | None:
        out = self.run(lambda c, *args: c._velocity_polynomial(*args), lo, hi)
        return None if out is None else out.to(self.dtype)

    def _search_polynomial(self, lo: Tensor, hi: Tensor) -> Tensor | None:
        out = self.run(lambda c, *args: c._search_polynomial(*args), lo, hi)
        return None if out is None else out.to(self.dtype)

    def extra_repr(self) -> str:
        return f"{type(self.base).__name__} in {self.base.dtype} computed in {self.dtype}"


def float32_view(curve: Curve, reuse: Curve | None = None) -> Curve:
    """The curve the arc-length machinery works on: ``curve`` itself, or for a float16 or
    bfloat16 curve a ``Float32View`` of it: ``reuse`` when that is already a view of this
    very curve (the view a table or an ``ArcLengthCurve`` holds, so that it answers for
    the curve), else a new one. Nothing is stored on ``curve``: whoever needs the view's
    identity to last holds the view."""
    if curve.dtype not in HALF_DTYPES:
        return curve
    if isinstance(reuse, Float32View) and reuse.base is curve:
        return reuse
    return Float32View(curve)


def evaluate(curve: Curve, name: str, t: Tensor, k: int, *,
             rounded: bool = True) -> Tensor | list[Tensor]:
    """``curve.<name>(t, k)`` (``_derivative`` or ``_derivatives``) computed in float32 for a
    half curve and with autocast off, returned in the curve's dtype (left in float32 when
    not ``rounded``)."""
    work = float32_view(curve)
    with no_autocast(curve.device):
        out = getattr(work, name)(t, k)
    return cast(out, curve.dtype) if rounded else out
